if(TARGET mcil_collect)
  mcil_add_test(test_collect_unit SOURCES collect_unit_test.cc LIBS mcil_collect)
  # runs the mcil binary as a child process (collect, kill, restart, inspect, render).
  mcil_add_test(test_collect_cli SOURCES collect_cli_test.cc LIBS mcil_collect TIMEOUT 600)
  add_dependencies(test_collect_cli mcil)
  # the MP4 writer through ffmpeg (ffprobe reads the files back; stand-in scripts for failures), its
  # SubRip subtitles and `mcil render --video`; the ffmpeg cases skip, saying so, where ffmpeg is not
  # installed.
  mcil_add_test(test_video SOURCES video_test.cc LIBS mcil_collect TIMEOUT 300)
  add_dependencies(test_video mcil)
endif()
