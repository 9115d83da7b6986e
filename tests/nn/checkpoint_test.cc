// checkpoint round trip and damage detection.
#include "nn/checkpoint.h"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <limits>
#include <vector>

#include "common/atomic_file.h"
#include "common/checksum.h"
#include "proto/checkpoint.pb.h"

namespace mcil::nn {
namespace {

namespace fs = std::filesystem;

std::unique_ptr<Params> make_params(int hidden = 8, bool extra = false) {
  auto p = std::make_unique<Params>();
  p->add("enc.w", {hidden, 5}, Init::fan_in(5));
  p->add("enc.b", {hidden}, Init::fan_in(5));
  p->add("out.w", {3, hidden}, Init::normal(0.2));
  if (extra) p->add("out.b", {3});
  p->allocate();
  p->init(11);
  return p;
}

std::string tmpdir() {
  auto d = fs::temp_directory_path() / ("mcil_nn_ckpt_" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d.string();
}

// runs f and returns the CheckpointError message ("" if none was thrown).
template <class Fn>
std::string error_of(Fn f) {
  try {
    f();
  } catch (const CheckpointError& e) {
    return e.what();
  }
  return "";
}

// rewrites the header of the checkpoint at `path` through `edit` (checksums made good again).
template <class Edit>
void rewrite_header(const std::string& path, Edit edit) {
  const std::string file = read_file(path);
  uint32_t hlen;
  std::memcpy(&hlen, file.data() + 8, 4);
  proto::CheckpointHeader h;
  ASSERT_TRUE(h.ParseFromString(file.substr(16, hlen)));
  edit(h);
  const std::string header = h.SerializeAsString();
  uint32_t nl = header.size(), nc = crc32(header);
  std::string out = file.substr(0, 8);
  out.append(reinterpret_cast<char*>(&nl), 4).append(reinterpret_cast<char*>(&nc), 4);
  out += header + file.substr(16 + hlen);
  write_file_atomic(path, out);
}

struct CheckpointTest : ::testing::Test {
  std::string dir = tmpdir();
  std::string path = dir + "/ckpt.bin";
  void TearDown() override { fs::remove_all(dir); }

  void write_sample() {
    auto p = make_params();
    Adam opt(p->size());
    for (size_t i = 0; i < p->size(); i++) p->grad()[i] = 0.01f * float(i % 7) - 0.02f;
    opt.step(p->value(), p->grad());
    opt.step(p->value(), p->grad());
    save_checkpoint(path, *p, &opt, {.step = 1234, .extra = {{"rng", std::string("\0\1\2", 3)}}});
  }
};

TEST_F(CheckpointTest, RoundTripRestoresParamsOptimizerAndState) {
  auto p = make_params();
  Adam opt(p->size());
  for (size_t i = 0; i < p->size(); i++) p->grad()[i] = 0.01f * float(i % 7) - 0.02f;
  opt.step(p->value(), p->grad());
  opt.step(p->value(), p->grad());
  save_checkpoint(path, *p, &opt, {.step = 1234, .extra = {{"rng", std::string("\0\1\2", 3)}}});

  auto q = make_params();
  q->init(99);  // different values before loading
  Adam qopt(q->size());
  CheckpointState st = load_checkpoint(path, *q, &qopt);
  EXPECT_EQ(st.step, 1234);
  ASSERT_EQ(st.extra.count("rng"), 1u);
  EXPECT_EQ(st.extra["rng"], std::string("\0\1\2", 3));
  EXPECT_EQ(qopt.t(), 2);
  EXPECT_EQ(std::memcmp(q->value(), p->value(), p->size() * sizeof(float)), 0);
  EXPECT_EQ(std::memcmp(qopt.m(), opt.m(), p->size() * sizeof(float)), 0);
  EXPECT_EQ(std::memcmp(qopt.v(), opt.v(), p->size() * sizeof(float)), 0);
  // the next step is identical: the run resumes exactly
  std::copy(p->grad(), p->grad() + p->size(), q->grad());
  opt.step(p->value(), p->grad());
  qopt.step(q->value(), q->grad());
  EXPECT_EQ(std::memcmp(q->value(), p->value(), p->size() * sizeof(float)), 0);
  // no temporary files are left behind
  int files = 0;
  for (auto& e : fs::directory_iterator(dir)) {
    files += 1;
    EXPECT_FALSE(is_temp_file(e.path().string()));
  }
  EXPECT_EQ(files, 1);
}

TEST_F(CheckpointTest, ParamsOnlyAndOptimizerAskedButMissing) {
  auto p = make_params();
  save_checkpoint(path, *p, nullptr);
  auto q = make_params();
  q->init(5);
  EXPECT_EQ(load_checkpoint(path, *q, nullptr).step, 0);
  EXPECT_EQ(q->value()[3], p->value()[3]);
  Adam opt(q->size());
  std::string e = error_of([&] { load_checkpoint(path, *q, &opt); });
  EXPECT_NE(e.find("no optimizer state"), std::string::npos) << e;
}

TEST_F(CheckpointTest, DamagedFilesAreRejectedWithTheFileNamed) {
  write_sample();
  const std::string good = read_file(path);
  auto q = make_params();
  Adam opt(q->size());
  auto load_bytes = [&](const std::string& bytes) {
    write_file_atomic(path, bytes);
    return error_of([&] { load_checkpoint(path, *q, &opt); });
  };
  std::string bad = good;
  bad[bad.size() - 5] ^= 0x40;  // payload byte
  std::string e = load_bytes(bad);
  EXPECT_NE(e.find("payload checksum mismatch"), std::string::npos) << e;
  EXPECT_NE(e.find(path), std::string::npos) << e;

  bad = good;
  bad[20] ^= 0x01;  // header byte
  e = load_bytes(bad);
  EXPECT_NE(e.find("header checksum mismatch"), std::string::npos) << e;

  e = load_bytes(good.substr(0, good.size() - 100));
  EXPECT_NE(e.find("truncated"), std::string::npos) << e;
  e = load_bytes(good.substr(0, 10));
  EXPECT_NE(e.find("bad magic"), std::string::npos) << e;
  e = load_bytes("hello world, not a checkpoint");
  EXPECT_NE(e.find("bad magic"), std::string::npos) << e;

  // nothing was modified by the failed loads
  auto fresh = make_params();
  EXPECT_EQ(std::memcmp(q->value(), fresh->value(), q->size() * sizeof(float)), 0);

  e = error_of([&] { load_checkpoint(dir + "/missing.bin", *q, &opt); });
  EXPECT_NE(e.find("missing.bin"), std::string::npos) << e;
}

TEST_F(CheckpointTest, UnknownVersionIsRefused) {
  write_sample();
  rewrite_header(path, [](proto::CheckpointHeader& h) { h.set_version(kCheckpointVersion + 1); });
  auto q = make_params();
  std::string e = error_of([&] { load_checkpoint(path, *q, nullptr); });
  EXPECT_NE(e.find("unknown checkpoint version " + std::to_string(kCheckpointVersion + 1)), std::string::npos) << e;
  rewrite_header(path, [](proto::CheckpointHeader& h) { h.set_version(0); });
  e = error_of([&] { load_checkpoint(path, *q, nullptr); });
  EXPECT_NE(e.find("unknown checkpoint version 0"), std::string::npos) << e;
}

// the running average (train.ema_decay) is a payload array of its own: it round-trips beside
// the parameters and Adam, a file without one leaves the caller's vector empty, a version-1 file
// (written before the average existed) still loads, and a non-finite average is refused.
TEST_F(CheckpointTest, AverageRoundTripsAndOlderFilesLoad) {
  auto p = make_params();
  Adam opt(p->size());
  std::vector<float> avg(p->size());
  for (size_t i = 0; i < avg.size(); ++i) avg[i] = 0.5f * p->value()[i] + 0.25f;
  save_checkpoint(path, *p, &opt, {.step = 7, .extra = {}}, avg.data());
  EXPECT_TRUE(verify_checkpoint(path).has_average);

  auto q = make_params();
  q->init(99);
  Adam qopt(q->size());
  std::vector<float> got;
  EXPECT_EQ(load_checkpoint(path, *q, &qopt, &got).step, 7);
  ASSERT_EQ(got.size(), avg.size());
  EXPECT_EQ(std::memcmp(got.data(), avg.data(), avg.size() * sizeof(float)), 0);
  EXPECT_EQ(std::memcmp(q->value(), p->value(), p->size() * sizeof(float)), 0);  // the trained values, not the average
  // without asking for it, and without Adam, the same file loads the parameters
  auto r = make_params();
  r->init(98);
  load_checkpoint(path, *r, nullptr);
  EXPECT_EQ(std::memcmp(r->value(), p->value(), p->size() * sizeof(float)), 0);

  // no average in the file: the vector comes back empty; a version-1 header of such a file loads
  save_checkpoint(path, *p, &opt);
  got.assign(3, 1.0f);
  load_checkpoint(path, *q, &qopt, &got);
  EXPECT_TRUE(got.empty());
  EXPECT_FALSE(verify_checkpoint(path).has_average);
  rewrite_header(path, [](proto::CheckpointHeader& h) { h.set_version(1); });
  EXPECT_NO_THROW(load_checkpoint(path, *q, &qopt, &got));
  EXPECT_NO_THROW(verify_checkpoint(path));

  // a version-1 header that claims an average is crafted, not old
  save_checkpoint(path, *p, &opt, {}, avg.data());
  rewrite_header(path, [](proto::CheckpointHeader& h) { h.set_version(1); });
  std::string e = error_of([&] { load_checkpoint(path, *q, &qopt, &got); });
  EXPECT_NE(e.find("version-1 header names averaged values"), std::string::npos) << e;

  // a NaN in the average: refused by load and verify, naming the tensor; nothing changed
  avg[2] = std::numeric_limits<float>::quiet_NaN();
  save_checkpoint(path, *p, &opt, {}, avg.data());
  q->init(97);
  const std::vector<float> before(q->value(), q->value() + q->size());
  got.clear();
  e = error_of([&] { load_checkpoint(path, *q, &qopt, &got); });
  EXPECT_NE(e.find("averaged values of tensor \"enc.w\" element 2"), std::string::npos) << e;
  EXPECT_TRUE(got.empty());
  EXPECT_EQ(std::memcmp(q->value(), before.data(), before.size() * sizeof(float)), 0);
  e = error_of([&] { verify_checkpoint(path); });
  EXPECT_NE(e.find("averaged values of tensor \"enc.w\" element 2"), std::string::npos) << e;
  e = error_of([&] { check_finite(path, *p, &opt, avg.data()); });
  EXPECT_NE(e.find("averaged values of tensor \"enc.w\" element 2"), std::string::npos) << e;
}

TEST_F(CheckpointTest, MismatchedModelNamesTensorsAndShapes) {
  write_sample();
  auto wider = make_params(16);
  std::string e = error_of([&] { load_checkpoint(path, *wider, nullptr); });
  EXPECT_NE(e.find("\"enc.w\": file has shape [8,5], model has [16,5]"), std::string::npos) << e;
  EXPECT_NE(e.find("\"out.w\""), std::string::npos) << e;
  auto more = make_params(8, true);
  e = error_of([&] { load_checkpoint(path, *more, nullptr); });
  EXPECT_NE(e.find("\"out.b\" [3] is in the model but not in the file"), std::string::npos) << e;
  Params fewer;
  fewer.add("enc.w", {8, 5});
  fewer.allocate();
  e = error_of([&] { load_checkpoint(path, fewer, nullptr); });
  EXPECT_NE(e.find("\"out.w\" [3,8] is in the file but not in the model"), std::string::npos) << e;
}

// a file of another model is a CheckpointMismatch (not damage); verify_checkpoint checks a file
// without a model: checksums and finite values, and gives its step and extra state.
TEST_F(CheckpointTest, AnotherModelIsAMismatchAndVerifyNeedsNoModel) {
  write_sample();
  auto kind = [&](Params& p) -> std::string {
    try {
      load_checkpoint(path, p, nullptr);
    } catch (const CheckpointMismatch&) {
      return "mismatch";
    } catch (const CheckpointError&) {
      return "error";
    }
    return "loaded";
  };
  auto wider = make_params(16);
  EXPECT_EQ(kind(*wider), "mismatch");
  const CheckpointState st = verify_checkpoint(path);
  EXPECT_EQ(st.step, 1234);
  EXPECT_EQ(st.extra.at("rng"), std::string("\0\1\2", 3));

  std::string file = read_file(path);
  file[file.size() - 3] ^= 0x10;  // in the payload
  write_file_atomic(path, file);
  EXPECT_EQ(kind(*wider), "error") << "damage is not a mismatch";
  std::string e = error_of([&] { verify_checkpoint(path); });
  EXPECT_NE(e.find(path), std::string::npos) << e;
  EXPECT_NE(e.find("payload checksum mismatch"), std::string::npos) << e;

  auto p = make_params();
  p->value()[3] = std::numeric_limits<float>::quiet_NaN();
  save_checkpoint(path, *p, nullptr);  // writes whatever it is given
  e = error_of([&] { verify_checkpoint(path); });
  EXPECT_NE(e.find("tensor \"enc.w\" element 3 is"), std::string::npos) << e;
  EXPECT_NE(e.find("non-finite"), std::string::npos) << e;
}

}  // namespace
}  // namespace mcil::nn
