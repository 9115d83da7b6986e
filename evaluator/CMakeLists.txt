# evaluators: the benchmarks (Multi-18, Chain-N), trained-model files, `mcil eval`, `mcil results`.
find_package(nlohmann_json 3 REQUIRED)
add_library(mcil_evaluator STATIC trained_model.cc episode.cc parallel.cc results.cc eval_cmd.cc fit_check.cc)
target_link_libraries(mcil_evaluator PUBLIC mcil_model mcil_sim mcil_actors mcil_collect mcil_lang mcil_use mcil_nn
                      mcil_proto mcil_common mcil_learner nlohmann_json::nlohmann_json)
