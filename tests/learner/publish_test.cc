// a resumed learner's dashboard history from its metrics file (learner/publish.h
// read_metrics_history): the published names, rows up to the resume step, rows logged again
// after an earlier resume replacing the old ones, lines cut by a crash skipped.
#include "learner/publish.h"

#include <gtest/gtest.h>

#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "tests/common/temp_dir.h"

namespace {

using mcil::learner::read_metrics_history;

std::map<std::string, std::vector<mcil::net::HistoryPoint>> by_name(const std::string& path, int64_t up_to) {
  std::map<std::string, std::vector<mcil::net::HistoryPoint>> out;
  for (auto& [name, points] : read_metrics_history(path, up_to)) out[name] = points;
  return out;
}

TEST(MetricsHistory, RowsUpToTheResumeStepUnderTheirPublishedNames) {
  mcil::testing::TempDir dir("mcil_publish");
  const std::string path = dir / "metrics.tsv";
  {
    std::ofstream f(path);
    f << "step\tloss\tnll_play_goal\tkl_play_goal\tgrad_norm\tframes_per_s\tseconds\tdata_ms\tlr\n";
    // the first run: 100..400, stopped (its checkpoint at 300)
    for (int s : {100, 200, 300, 400}) f << s << "\t" << 5.0 - s / 1000.0 << "\t1.5\t0.25\t3\t800\t10\t1\t0.001\n";
    // resumed at 300: 400 and 500 logged again, then a line cut short by a crash
    for (int s : {400, 500}) f << s << "\t" << 1.0 << "\t1.5\t0.25\t3\t800\t10\t1\t0.001\n";
    f << "600\t0.9\t1.4";
  }
  const auto h = by_name(path, 500);
  ASSERT_EQ(h.size(), 5u) << "loss, nll/, kl/, grad_norm, frames_per_s; not seconds, data_ms, lr";
  for (const char* n : {"loss", "nll/play_goal", "kl/play_goal", "grad_norm", "frames_per_s"})
    EXPECT_TRUE(h.count(n)) << n;
  const auto& loss = h.at("loss");
  ASSERT_EQ(loss.size(), 5u);
  std::vector<int64_t> steps;
  for (const auto& p : loss) steps.push_back(p.step);
  EXPECT_EQ(steps, (std::vector<int64_t>{100, 200, 300, 400, 500}));
  EXPECT_DOUBLE_EQ(loss[0].value, 4.9);
  EXPECT_DOUBLE_EQ(loss[3].value, 1.0) << "step 400 as logged again after the resume";
  EXPECT_EQ(loss[0].unix_ms, 0) << "the file has no wall times";
  EXPECT_DOUBLE_EQ(h.at("kl/play_goal")[2].value, 0.25);
  // resumed at 300: only what that checkpoint had seen
  EXPECT_EQ(by_name(path, 300).at("loss").size(), 3u);
  // nothing to read
  EXPECT_TRUE(read_metrics_history(dir / "missing.tsv", 500).empty());
  {
    std::ofstream f(dir / "foreign.tsv");
    f << "a\tb\n1\t2\n";
  }
  EXPECT_TRUE(read_metrics_history(dir / "foreign.tsv", 500).empty());
}

}  // namespace
