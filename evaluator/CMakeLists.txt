# evaluators: the benchmarks (Multi-18, Chain-N), trained-model files, `mcil eval`, `mcil results`.
find_package(nlohmann_json 3 REQUIRED)
set(CURSES_NEED_NCURSES TRUE)
find_package(Curses REQUIRED)  # mcil dashboard's terminal UI (libncurses-dev)
add_library(mcil_evaluator STATIC trained_model.cc episode.cc benchmark.cc parallel.cc results.cc eval_cmd.cc fit_check.cc overfit.cc live.cc
            dashboard_view.cc dashboard.cc interact.cc)
target_link_libraries(mcil_evaluator PUBLIC mcil_model mcil_sim mcil_actors mcil_collect mcil_lang mcil_use mcil_nn
                      mcil_proto mcil_common mcil_learner mcil_net nlohmann_json::nlohmann_json
                      ${CURSES_LIBRARIES})
target_include_directories(mcil_evaluator PRIVATE ${CURSES_INCLUDE_DIRS})
# `mcil results --png` runs evaluator/plots.py of this source tree with ${MCIL_PYTHON} (matplotlib);
# $MCIL_PYTHON and $MCIL_PLOTS override them at run time (eval_cmd.cc).
target_compile_definitions(mcil_evaluator PRIVATE MCIL_DEFAULT_PYTHON="${MCIL_PYTHON}"
                           MCIL_DEFAULT_PLOTS="${CMAKE_CURRENT_SOURCE_DIR}/plots.py")
