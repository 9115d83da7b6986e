#include <gtest/gtest.h>

#include <cstdlib>
#include <string>

namespace {

std::string mpirun_prefix(int ranks) {
  return "OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1 "
         "mpirun --oversubscribe -np " +
         std::to_string(ranks) + " ";
}

TEST(Dist, SingleProcessWithoutMpirun) {
  EXPECT_EQ(std::system(MCIL_BINARY_DIR "/tests/learner/dist_main > /dev/null"), 0);
}

TEST(Dist, TwoAndThreeRanksAverageExactly) {
  for (int r : {2, 3}) {
    const std::string cmd = mpirun_prefix(r) + MCIL_BINARY_DIR "/tests/learner/dist_main > /dev/null";
    EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  }
}

}  // namespace
