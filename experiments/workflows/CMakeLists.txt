# quadtune_workflows: the tune run and the verify run. Depends on io/, tuning/, verification/.
add_library(quadtune_workflows
  settings.cpp        # [tune], [verify] -> TuneSettings, CampaignSettings; the manifest's start
  tune_run.cpp        # tune: setup from files, history.csv, best.toml, report.md
  tune_record.cpp     # tune: the record of every evaluation, its checkpoint, what --resume continues from
  tune_ranks.cpp      # tune under mpirun: rank 0 searches, every rank flies its share of each candidate
  verify_run.cpp      # verify: campaign setup from the experiment file and the flags, the fingerprint
  verify_campaign.cpp # verify: run records as bytes, the checkpoint, the batch loop (ranks, sequential stopping)
  verify_outputs.cpp  # verify: runs/summary/comparison.csv, time series, report.md, the manifest's part
  verify_figures.cpp  # verify: metrics.png, improvements.png
)
add_library(quadtune::workflows ALIAS quadtune_workflows)
quadtune_cold_library(quadtune_workflows)
target_link_libraries(quadtune_workflows
  PUBLIC quadtune::io quadtune::tuning quadtune::verification
  PRIVATE Boost::headers)
