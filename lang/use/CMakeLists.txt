# mcil_use: pretrained sentence encoders for TransferLangLfP (Universal Sentence Encoder lite).
find_package(nlohmann_json 3 REQUIRED)
add_library(mcil_use STATIC
  nfkc.cc
  tokenizer.cc
  tfjs_weights.cc
  use_lite.cc
  sentence_encoder.cc
  embed_cmd.cc)
target_link_libraries(mcil_use PUBLIC mcil_common Eigen3::Eigen nlohmann_json::nlohmann_json OpenMP::OpenMP_CXX)
# one sentence is a few small matmuls: OpenMP threads inside Eigen's GEMM only add spin-waits
# (and oversubscribe the cores the actors/learner use), so this library's Eigen stays serial.
target_compile_definitions(mcil_use PRIVATE EIGEN_DONT_PARALLELIZE)
