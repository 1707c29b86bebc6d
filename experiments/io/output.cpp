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

void TimeseriesCsvSink::begin(std::span<const std::string> extra) {
  seen_ = written_ = 0;
  buf_ =
      "t,x,y,z,vx,vy,vz,phi,theta,psi,p,q,r,"
      "x_ref,y_ref,z_ref,vx_ref,vy_ref,vz_ref,ax_ref,ay_ref,az_ref,psi_ref,phi_ref,theta_ref,"
      "x_meas,y_meas,z_meas,phi_meas,theta_meas,psi_meas,T,tau_phi,tau_theta,tau_psi,"
      "u_pid_phi,u_pid_theta,u_pid_psi,u_nn_phi,u_nn_theta,u_nn_psi,mass,d_z,d_phi,d_theta,d_psi,"
      "T_cmd,tau_phi_cmd,tau_theta_cmd,tau_psi_cmd,phi_ref_cmd,theta_ref_cmd";
  for (const auto& c : extra) buf_ += "," + c;
  buf_ += ",p_meas,q_meas,r_meas";  // added later than the controller columns: columns are only appended
  buf_ += '\n';
}

void TimeseriesCsvSink::record(const StepRecord& r, std::span<const double> extra) {
  if (seen_++ % every_ != 0) return;
  ++written_;
  auto put = [this](double v) {
    append_number(buf_, v);
    buf_ += ',';
  };
  put(r.t);
  for (int i = 0; i < 12; ++i) put(r.state[i]);
  for (int i = 0; i < 3; ++i) put(r.ref.pos[i]);
  for (int i = 0; i < 3; ++i) put(r.ref.vel[i]);
  for (int i = 0; i < 3; ++i) put(r.ref.acc[i]);
  put(r.ref.psi);
  put(r.phi_ref);
  put(r.theta_ref);
  for (double m : r.meas) put(m);
  put(r.applied.thrust_N);
  for (double v : r.applied.torque_Nm) put(v);
  for (double v : r.attitude.u_fb) put(v);
  for (double v : r.attitude.u_nn) put(v);
  put(r.mass);
  put(r.disturbance.d_z);
  for (double v : r.disturbance.d_torque) put(v);
  put(r.commanded.thrust_N);
  for (double v : r.commanded.torque_Nm) put(v);
  put(r.phi_ref_cmd);
  put(r.theta_ref_cmd);
  for (double v : extra) put(v);
  for (double v : r.rates_meas) put(v);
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

std::string metrics_csv(const RunResult& r) {
  std::string out = "channel,metric,value\n";
  const bool ok = r.status == RunStatus::kOk;
  for (int c = 0; c < kNumChannels; ++c) {
    const bool has_iac = c != kChX && c != kChY;
    for (int m = 0; m < (has_iac ? 7 : 6); ++m) {
      out += kChannelNames[c];
      out += ',';
      out += kMetricNames[m];
      out += ',';
      append_number(out, ok ? r.metrics.channel[c][m] : std::numeric_limits<double>::quiet_NaN());
      out += '\n';
    }
  }
  // The requirement rows, after the tracking ones (columns and rows are only ever appended).
  for (const RequirementRow& row : requirement_rows(r.requirements)) {
    out += requirement_channel_name(row.channel);
    out += ',';
    out += kRequirementNames[row.metric];
    out += ',';
    append_number(out, ok ? row.value : std::numeric_limits<double>::quiet_NaN());
    out += '\n';
  }
  return out;
}

}  // namespace quadtune
