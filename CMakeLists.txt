cmake_minimum_required(VERSION 3.22)
project(mcil LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

# build types: Release (default, -O2), Debug, ASan (address + undefined sanitizers).
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Release, Debug, RelWithDebInfo or ASan" FORCE)
endif()
set(CMAKE_CXX_FLAGS_RELEASE "-O2 -DNDEBUG")
set(CMAKE_C_FLAGS_RELEASE "-O2 -DNDEBUG")
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g -DNDEBUG")
set(CMAKE_CXX_FLAGS_ASAN "-O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=undefined")
set(CMAKE_C_FLAGS_ASAN "${CMAKE_CXX_FLAGS_ASAN}")
set(CMAKE_EXE_LINKER_FLAGS_ASAN "-fsanitize=address,undefined")
set(CMAKE_SHARED_LINKER_FLAGS_ASAN "-fsanitize=address,undefined")

# mcil is built where it runs (install-deps + build), so tune for this CPU by default.
option(MCIL_NATIVE "compile with -march=native (AVX2/FMA for Eigen); turn off for portable binaries" ON)
if(MCIL_NATIVE)
  add_compile_options(-march=native)
endif()

add_compile_options(-Wall -Wextra -Wno-unused-parameter)
# CI builds with warnings as errors (.ci/run: MCIL_WERROR=1 deploy/test.sh); off by default, so a
# newer compiler's new warning does not stop a user's build.
option(MCIL_WERROR "treat compiler warnings as errors" OFF)
if(MCIL_WERROR)
  add_compile_options(-Werror)
  # GCC 12's own AVX-512 intrinsics (`__m512 __Y = __Y;` in _mm512_undefined_ps)
  # trip -Wuninitialized and -Wmaybe-uninitialized when Eigen's GEMM packing inlines them under
  # -march=native on an AVX-512 machine: printed, not errors, with GCC 12.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    add_compile_options(-Wno-error=uninitialized -Wno-error=maybe-uninitialized)
  endif()
endif()
# every Eigen user (nn/, lang/use/, ...) instantiates Eigen's products with the same stack limit,
# so single-threaded products keep their blocks on the stack (no malloc in a training step).
add_compile_definitions(EIGEN_STACK_ALLOCATION_LIMIT=2097152)

find_package(Threads REQUIRED)
find_package(OpenMP REQUIRED)
find_package(Protobuf REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(mujoco REQUIRED)
find_package(GTest REQUIRED)
find_package(benchmark QUIET)
find_package(MPI COMPONENTS CXX)
find_package(PkgConfig REQUIRED)
pkg_check_modules(ZMQ REQUIRED IMPORTED_TARGET libzmq)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)
find_package(Curses REQUIRED)
find_package(PNG REQUIRED)
find_package(ZLIB REQUIRED)

include_directories(${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR})

enable_testing()
include(GoogleTest)

# Debian's /usr/bin/python3 (not a python3 earlier on PATH): the Python the mcil module is built
# for and tested with, and the one `mcil results --png` runs evaluator/plots.py with.
set(MCIL_PYTHON /usr/bin/python3 CACHE FILEPATH "the Python of the mcil module, its tests and evaluator/plots.py")

# one library per part of the system; each folder owns its CMakeLists.txt.
foreach(part common proto net sim nn model lang actors replay learner evaluator deploy cli)
  if(EXISTS ${CMAKE_SOURCE_DIR}/${part}/CMakeLists.txt)
    add_subdirectory(${part})
  endif()
endforeach()
add_subdirectory(tests)

# the `import mcil` Python module (python/), for Debian's /usr/bin/python3 (not a python3 earlier on
# PATH): built when pybind11 (pybind11-dev) and that Python's headers (python3-dev) are found, never
# in ASan builds (a plain interpreter cannot load a sanitized module).
if(NOT CMAKE_BUILD_TYPE STREQUAL "ASan" AND EXISTS ${CMAKE_SOURCE_DIR}/python/CMakeLists.txt)
  set(Python3_EXECUTABLE ${MCIL_PYTHON})
  set(PYTHON_EXECUTABLE ${MCIL_PYTHON})  # pybind11's older (FindPythonLibsNew) mode
  find_package(Python3 COMPONENTS Interpreter Development.Module QUIET)
  if(Python3_FOUND)
    find_package(pybind11 CONFIG QUIET)
  endif()
endif()
if(pybind11_FOUND)
  add_subdirectory(python)
else()
  message(STATUS "python: pybind11-dev or the headers of ${MCIL_PYTHON} not found (or an ASan build); "
                 "the mcil Python module is not built")
endif()

if(benchmark_FOUND AND EXISTS ${CMAKE_SOURCE_DIR}/bench/CMakeLists.txt)
  add_subdirectory(bench)
endif()
