# quadtune_study: the paper study (quadtune reproduce). Depends on workflows/ and below.
add_library(quadtune_study
  paper_figures.cpp   # the paper's Figures 2-17 from quadtune's data
  reproduce.cpp       # reproduce: the paper study (tune, verify, tables, conditions, figures)
)
add_library(quadtune::study ALIAS quadtune_study)
target_link_libraries(quadtune_study PUBLIC quadtune::workflows PRIVATE Boost::headers)
