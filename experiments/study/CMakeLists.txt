# quadtune_study: the paper study (quadtune reproduce). Depends on workflows/ and below.
add_library(quadtune_study
  paper_figures.cpp     # the paper's Figures 2-17 from quadtune's data
  reproduce.cpp         # reproduce: Study::run, the study's steps in order; run_reproduce
  study_config.cpp      # paper.toml: load_study_config
  study_tables.cpp      # averaged_improvement (joint paired bootstrap), Tables 1-2, per trajectory
  study_stages.cpp      # the tuning stages and the verification campaigns
  study_conditions.cpp  # the conditions (a)-(e): campaigns, conditions.csv/.md, figures
  study_model_error.cpp  # the model-error conditions (issue 13), both FEL arms; Table 3
  study_figures.cpp     # the figures' flights and the paper's figures per trajectory
  study_readme.cpp      # README.md
  study_manifest.cpp    # manifest.json's reproduce part
  study_ranks.cpp       # the study over MPI ranks: the messages of its steps
)
add_library(quadtune::study ALIAS quadtune_study)
quadtune_cold_library(quadtune_study)
target_link_libraries(quadtune_study PUBLIC quadtune::workflows PRIVATE Boost::headers)
