#include "experiments/io/output.h"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include "sim/keys.h"

namespace quadtune {

void append_number(std::string& out, double v) { out += number_text(v); }

namespace {
// "<what>: <the system's reason>", with the errno of the call that failed (never "Success": a
// short write without errno says so).
std::runtime_error io_error(const std::string& what, int err) {
  return std::runtime_error(what + ": " +
                            (err != 0 ? std::strerror(err) : "short write (no system error reported)"));
}
}  // namespace

AtomicFile::AtomicFile(const std::filesystem::path& final_path) : final_(final_path) {
  std::string templ = (final_.parent_path() / ("." + final_.filename().string() + ".tmp-XXXXXX")).string();
  const int fd = ::mkostemp(templ.data(), O_CLOEXEC);
  if (fd < 0) throw io_error(final_.string() + ": cannot create a temporary file beside it", errno);
  tmp_ = templ;
  // mkostemp creates the file 0600; the result is an ordinary file (0666 less the umask).
  const mode_t mask = ::umask(0);
  ::umask(mask);
  ::fchmod(fd, 0666 & ~mask);
  f_ = ::fdopen(fd, "wb");
  if (!f_) {
    const int e = errno;
    ::close(fd);
    ::unlink(tmp_.c_str());
    throw io_error(tmp_.string() + ": cannot open", e);
  }
}

AtomicFile::~AtomicFile() {
  if (f_) {
    std::fclose(f_);
    ::unlink(tmp_.c_str());
  }
}

void AtomicFile::write(const std::string& s) {
  if (!f_) throw std::runtime_error(final_.string() + ": write after commit");
  errno = 0;
  if (std::fwrite(s.data(), 1, s.size(), f_) != s.size())
    throw io_error(tmp_.string() + ": write failed", errno);
}

void AtomicFile::commit() {
  if (!f_) throw std::runtime_error(final_.string() + ": committed twice");
  errno = 0;
  if (std::fflush(f_) != 0) throw io_error(tmp_.string() + ": write failed", errno);
  if (::fsync(::fileno(f_)) != 0) throw io_error(tmp_.string() + ": fsync failed", errno);
  std::FILE* f = f_;
  f_ = nullptr;
  if (std::fclose(f) != 0) {
    const int e = errno;
    ::unlink(tmp_.c_str());
    throw io_error(tmp_.string() + ": close failed", e);
  }
  if (::rename(tmp_.c_str(), final_.c_str()) != 0) {
    const int e = errno;
    ::unlink(tmp_.c_str());
    throw io_error(final_.string() + ": cannot rename " + tmp_.filename().string() + " into place", e);
  }
}

void write_text_atomic(const std::filesystem::path& path, const std::string& content) {
  AtomicFile f(path);
  f.write(content);
  f.commit();
}

TimeseriesCsvSink::TimeseriesCsvSink(const std::filesystem::path& path, long every)
    : file_(path), every_(every) {
  if (every < 1)
    throw std::invalid_argument("TimeseriesCsvSink: every must be >= 1, got " + std::to_string(every));
}

std::vector<std::string> timeseries_columns(std::span<const std::string> extra) {
  std::vector<std::string> out;
  for (std::string_view c : split_text(
           "t,x,y,z,vx,vy,vz,phi,theta,psi,p,q,r,"
           "x_ref,y_ref,z_ref,vx_ref,vy_ref,vz_ref,ax_ref,ay_ref,az_ref,psi_ref,phi_ref,theta_ref,"
           "x_meas,y_meas,z_meas,phi_meas,theta_meas,psi_meas,T,tau_phi,tau_theta,tau_psi,"
           "u_pid_phi,u_pid_theta,u_pid_psi,u_nn_phi,u_nn_theta,u_nn_psi,mass,d_z,d_phi,d_theta,d_psi,"
           "T_cmd,tau_phi_cmd,tau_theta_cmd,tau_psi_cmd,phi_ref_cmd,theta_ref_cmd",
           ','))
    out.emplace_back(c);
  out.insert(out.end(), extra.begin(), extra.end());
  // Added later than the controller columns: columns are only appended.
  for (const char* c : {"p_meas", "q_meas", "r_meas"}) out.emplace_back(c);
  return out;
}

void append_timeseries_values(const StepRecord& r, std::span<const double> extra, std::vector<double>& out) {
  out.push_back(r.t);
  for (int i = 0; i < 12; ++i) out.push_back(r.state[i]);
  for (int i = 0; i < 3; ++i) out.push_back(r.ref.pos[i]);
  for (int i = 0; i < 3; ++i) out.push_back(r.ref.vel[i]);
  for (int i = 0; i < 3; ++i) out.push_back(r.ref.acc[i]);
  out.push_back(r.ref.psi);
  out.push_back(r.phi_ref);
  out.push_back(r.theta_ref);
  out.insert(out.end(), r.meas.begin(), r.meas.end());
  out.push_back(r.applied.thrust_N);
  out.insert(out.end(), r.applied.torque_Nm.begin(), r.applied.torque_Nm.end());
  out.insert(out.end(), r.attitude.u_fb.begin(), r.attitude.u_fb.end());
  out.insert(out.end(), r.attitude.u_nn.begin(), r.attitude.u_nn.end());
  out.push_back(r.mass);
  out.push_back(r.disturbance.d_z);
  out.insert(out.end(), r.disturbance.d_torque.begin(), r.disturbance.d_torque.end());
  out.push_back(r.commanded.thrust_N);
  out.insert(out.end(), r.commanded.torque_Nm.begin(), r.commanded.torque_Nm.end());
  out.push_back(r.phi_ref_cmd);
  out.push_back(r.theta_ref_cmd);
  out.insert(out.end(), extra.begin(), extra.end());
  out.insert(out.end(), r.rates_meas.begin(), r.rates_meas.end());
}

void TimeseriesCsvSink::begin(std::span<const std::string> extra) {
  seen_ = written_ = 0;
  buf_ = join_text(timeseries_columns(extra), ",") + '\n';
}

void TimeseriesCsvSink::record(const StepRecord& r, std::span<const double> extra) {
  if (seen_++ % every_ != 0) return;
  ++written_;
  row_.clear();
  append_timeseries_values(r, extra, row_);
  for (double v : row_) {
    append_number(buf_, v);
    buf_ += ',';
  }
  buf_.back() = '\n';
  if (buf_.size() > (1u << 20)) {
    file_.write(buf_);
    buf_.clear();
  }
}

void TimeseriesCsvSink::commit() {
  file_.write(buf_);
  buf_.clear();
  file_.commit();
}

std::vector<MetricRow> metric_rows(const RunResult& r) {
  std::vector<MetricRow> out;
  const bool ok = r.status == RunStatus::kOk;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int c = 0; c < kNumChannels; ++c) {
    const bool has_iac = c != kChX && c != kChY;
    for (int m = 0; m < (has_iac ? 7 : 6); ++m)
      out.push_back({kChannelNames[c], kMetricNames[m], ok ? r.metrics.channel[c][m] : nan});
  }
  // The requirement rows, after the tracking ones (columns and rows are only ever appended).
  for (const RequirementRow& row : requirement_rows(r.requirements))
    out.push_back({requirement_channel_name(row.channel), kRequirementNames[row.metric], ok ? row.value : nan});
  return out;
}

std::string metrics_csv(const RunResult& r) {
  std::string out = "channel,metric,value\n";
  for (const MetricRow& row : metric_rows(r)) {
    out += row.channel;
    out += ',';
    out += row.metric;
    out += ',';
    append_number(out, row.value);
    out += '\n';
  }
  return out;
}

}  // namespace quadtune
