# scripted skills, the play agent and demonstrations; collect/ (shards, `mcil collect`) builds on them.
add_library(mcil_actors STATIC skills.cc play_agent.cc skills_cmd.cc)
target_link_libraries(mcil_actors PUBLIC mcil_sim mcil_proto mcil_common)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/collect/CMakeLists.txt)
  add_subdirectory(collect)
endif()
