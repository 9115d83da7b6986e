# wire and file formats (protobuf) and the config loader.
file(GLOB MCIL_PROTOS ${CMAKE_CURRENT_SOURCE_DIR}/*.proto)
add_library(mcil_proto STATIC ${MCIL_PROTOS} config.cc ${CMAKE_CURRENT_BINARY_DIR}/embedded_configs.cc)
# protos import each other by bare name (import "shard.proto"); code is generated under build/proto/.
file(MAKE_DIRECTORY ${CMAKE_BINARY_DIR}/proto)
protobuf_generate(TARGET mcil_proto IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} PROTOC_OUT_DIR ${CMAKE_BINARY_DIR}/proto)
target_link_libraries(mcil_proto PUBLIC protobuf::libprotobuf)
target_include_directories(mcil_proto PUBLIC ${CMAKE_BINARY_DIR} ${CMAKE_BINARY_DIR}/proto ${CMAKE_SOURCE_DIR})
# no warnings from generated code
set_source_files_properties(${MCIL_PROTOS} PROPERTIES COMPILE_OPTIONS "-w")

# configs/*.pbtxt are compiled into the binary so `mcil run` works with no files around.
# CONFIGURE_DEPENDS: a new configs/*.pbtxt is embedded by the next build without a manual re-run of cmake.
file(GLOB MCIL_CONFIGS CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/configs/*.pbtxt)
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/embedded_configs.cc
  COMMAND ${CMAKE_COMMAND} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/embedded_configs.cc
          -DCONFIG_DIR=${CMAKE_SOURCE_DIR}/configs -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_configs.cmake
  DEPENDS ${MCIL_CONFIGS} ${CMAKE_CURRENT_SOURCE_DIR}/embed_configs.cmake)
