# small shared utilities: checksums, atomic files, logging, command-line flags.
add_library(mcil_common STATIC checksum.cc atomic_file.cc log.cc flags.cc)
target_link_libraries(mcil_common PUBLIC ZLIB::ZLIB Threads::Threads)
