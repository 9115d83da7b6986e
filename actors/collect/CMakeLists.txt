# `mcil collect`, `mcil inspect`, `mcil render`: parallel actors writing episode shards, and tools
# to look at them (PNG frames; MP4 video through an ffmpeg child process, captions as SubRip subtitles).
# Added by actors/CMakeLists.txt.
add_library(mcil_collect STATIC collect.cc events.cc inspect.cc render.cc png.cc subtitles.cc video.cc)
target_link_libraries(mcil_collect PUBLIC mcil_replay mcil_actors mcil_sim mcil_proto mcil_common PNG::PNG)
