#include "evaluator/results.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "common/atomic_file.h"
#include "common/log.h"
#include "nn/params.h"

namespace mcil::eval {

using nlohmann::json;

std::string record_to_json(const EpisodeRecord& r) {
  json j;
  j["format"] = kResultsFormat;
  j["episode"] = r.episode;
  j["evaluator"] = r.evaluator;
  j["method"] = r.method;
  j["param_step"] = r.param_step;
  j["param_version"] = r.param_version;
  j["kind"] = r.kind == EpisodeKind::kMulti ? "multi" : "chain";
  j["tasks"] = r.tasks;
  j["instructions"] = r.instructions;
  j["seed"] = r.seed;
  if (r.kind == EpisodeKind::kChain) j["chain_protocol"] = r.chain_protocol;
  if (!r.instruction_set.empty()) j["instruction_set"] = r.instruction_set;
  if (r.eval_seed) j["eval_seed"] = r.eval_seed;
  if (r.starts != "neutral") j["starts"] = r.starts;
  if (r.lost) {
    j["lost"] = true;
  } else {
    j["success"] = r.success;
    j["valid"] = r.valid;
    j["steps"] = r.steps;
    const bool any_other =
        std::any_of(r.other_done.begin(), r.other_done.end(), [](const auto& v) { return !v.empty(); });
    if (any_other) j["other_done"] = r.other_done;
  }
  return j.dump();
}

EpisodeRecord record_from_json(const std::string& line, const std::string& origin) {
  json j;
  try {
    j = json::parse(line);
  } catch (const std::exception& e) {
    throw std::runtime_error(origin + ": not JSON: " + e.what());
  }
  EpisodeRecord r;
  try {
    if (!j.is_object()) throw std::runtime_error("not a JSON object");
    if (j.at("format").get<int>() != kResultsFormat)
      throw std::runtime_error("unknown format " + j.at("format").dump() + " (this build reads " +
                               std::to_string(kResultsFormat) + ")");
    r.episode = j.at("episode").get<int>();
    r.evaluator = j.value("evaluator", 0);
    r.method = j.at("method").get<std::string>();
    r.param_step = j.value("param_step", int64_t{0});
    r.param_version = j.value("param_version", std::string());
    const std::string kind = j.at("kind").get<std::string>();
    if (kind != "multi" && kind != "chain") throw std::runtime_error("kind must be multi or chain, got " + kind);
    r.kind = kind == "multi" ? EpisodeKind::kMulti : EpisodeKind::kChain;
    r.tasks = j.at("tasks").get<std::vector<std::string>>();
    r.instructions = j.value("instructions", std::vector<std::string>());
    r.seed = j.value("seed", uint64_t{0});
    r.lost = j.value("lost", false);
    r.instruction_set = j.value("instruction_set", std::string());
    r.eval_seed = j.value("eval_seed", uint64_t{0});
    r.starts = j.value("starts", std::string("neutral"));  // older files, and neutral starts: no field
    start_scheme_from_name(r.starts);                      // throws for another value
    if (r.kind == EpisodeKind::kChain) {
      r.chain_protocol = j.value("chain_protocol", std::string("continue"));  // older files: continue
      chain_protocol_from_name(r.chain_protocol);                             // throws for another value
    }
    if (!r.lost) {
      r.success = j.at("success").get<std::vector<bool>>();
      r.valid = j.value("valid", std::vector<bool>());
      r.steps = j.value("steps", std::vector<int>());
      r.other_done = j.value("other_done", std::vector<std::vector<std::string>>());
      if (!r.other_done.empty() && r.other_done.size() != r.tasks.size())
        throw std::runtime_error("other_done has " + std::to_string(r.other_done.size()) + " stages, tasks " +
                                 std::to_string(r.tasks.size()));
      for (const auto& stage : r.other_done)
        for (const auto& t : stage)
          if (!sim::task_from_name(t)) throw std::runtime_error("other_done: unknown task '" + t + "'");
      if (r.success.size() != r.tasks.size())
        throw std::runtime_error("success has " + std::to_string(r.success.size()) + " stages, tasks " +
                                 std::to_string(r.tasks.size()));
    }
    if (r.tasks.empty()) throw std::runtime_error("no tasks");
    if (r.kind == EpisodeKind::kMulti && r.tasks.size() != 1) throw std::runtime_error("a multi episode has one task");
    for (const auto& t : r.tasks)
      if (!sim::task_from_name(t)) throw std::runtime_error("unknown task '" + t + "'");
  } catch (const json::exception& e) {
    throw std::runtime_error(origin + ": bad or missing field: " + e.what());
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(origin + ": " + e.what());
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(origin + ": " + e.what());
  }
  return r;
}

EpisodeRecord make_record(const EpisodeSpec& ep, const std::vector<StageResult>& stages, Method m, int64_t param_step,
                          const std::string& param_version, int evaluator, ChainProtocol protocol) {
  EpisodeRecord r;
  r.method = method_name(m);
  r.param_step = param_step;
  r.param_version = param_version;
  r.kind = ep.kind;
  for (auto t : ep.tasks) r.tasks.emplace_back(sim::task_name(t));
  r.instructions = ep.instructions;
  for (const auto& s : stages) {
    r.success.push_back(s.success);
    r.valid.push_back(s.valid);
    r.steps.push_back(s.steps);
    auto& other = r.other_done.emplace_back();
    for (auto t : s.other_done) other.emplace_back(sim::task_name(t));
  }
  r.seed = ep.seed;
  r.episode = ep.index;
  r.evaluator = evaluator;
  if (ep.kind == EpisodeKind::kChain) r.chain_protocol = chain_protocol_name(protocol);
  r.instruction_set = ep.instruction_set;
  r.eval_seed = ep.eval_seed;
  r.starts = start_scheme_name(ep.starts);
  return r;
}

namespace {
// where the text of results file `path` ends once a torn last line is dropped: text.size() when
// the file ends with a newline or its last line is a whole record, else that line's start (with
// a warning naming the file and line). only the last line can be torn: every writer ends a line
// with its newline, so a line followed by another was written whole.
size_t without_torn_last_line(const std::string& text, const std::string& path) {
  if (text.empty() || text.back() == '\n') return text.size();
  const size_t nl = text.rfind('\n');
  const size_t start = nl == std::string::npos ? 0 : nl + 1;
  const int line_no = 1 + static_cast<int>(std::count(text.begin(), text.begin() + static_cast<long>(start), '\n'));
  try {
    record_from_json(text.substr(start), path + ":" + std::to_string(line_no));
    return text.size();
  } catch (const std::exception& e) {
    MCIL_LOG(warn) << "skipping a torn last line (no newline at the end of the file, not a whole record: a write cut "
                      "short, e.g. by a full disk): "
                   << e.what();
  }
  return start;
}
}  // namespace

std::vector<EpisodeRecord> read_results(const std::string& path) { return parse_results(read_file(path), path); }

std::vector<EpisodeRecord> parse_results(std::string text, const std::string& name) {
  text.resize(without_torn_last_line(text, name));
  std::vector<EpisodeRecord> out;
  std::istringstream in(text);
  std::string line;
  for (int no = 1; std::getline(in, line); ++no) {
    if (line.empty()) continue;
    out.push_back(record_from_json(line, name + ":" + std::to_string(no)));
  }
  return out;
}

ResultsWriter::ResultsWriter(const std::string& path, bool append) : path_(path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  // /dev/stdout, /dev/fd/N, /proc/self/fd/N: a descriptor of this process, written directly even
  // when it is redirected to a regular file (renaming over that file would lose the rest of stdout)
  const bool descriptor = path.rfind("/dev/", 0) == 0 || path.rfind("/proc/", 0) == 0;
  // a link is followed: the file it names is the one replaced
  if (!descriptor && fs::is_symlink(path, ec)) {
    const fs::path target = fs::canonical(path, ec);
    if (!ec) path_ = target.string();
  }
  const bool exists = fs::exists(path_, ec);
  if (descriptor ||
      (exists && !fs::is_regular_file(path_, ec))) {  // a pipe or device: nothing to keep, nothing to rename over
    f_ = std::fopen(path_.c_str(), append ? "a" : "w");
    if (!f_) fail("open", errno);
    return;
  }
  const fs::path dir = fs::path(path_).parent_path();
  if (!dir.empty()) fs::create_directories(dir, ec);
  std::string old;
  if (append && exists) {
    old = read_file(path_);  // throws IoError naming the file
    old.resize(without_torn_last_line(old, path_));
    if (!old.empty() && old.back() != '\n') old += '\n';  // a whole last record without its newline
  }
  tmp_ = path_ + ".tmp." + std::to_string(::getpid());
  f_ = std::fopen(tmp_.c_str(), "w");
  if (!f_) fail("create a temporary file for", errno);
  errno = 0;
  if (std::fwrite(old.data(), 1, old.size(), f_) != old.size() || std::fflush(f_) != 0) {
    const int err = errno;  // the destructor of an object whose constructor throws does not run: clean up here
    std::fclose(f_);
    f_ = nullptr;
    ::unlink(tmp_.c_str());
    fail("write", err);
  }
}

ResultsWriter::~ResultsWriter() {
  if (f_) std::fclose(f_);
  if (!committed_ && !tmp_.empty()) ::unlink(tmp_.c_str());
}

void ResultsWriter::fail(const std::string& what, int err) const {
  throw std::runtime_error("cannot " + what + " the results file " + path_ +
                           (tmp_.empty() ? std::string() : " (through " + tmp_ + ")") + ": " +
                           (err ? std::strerror(err) : "write error"));
}

void ResultsWriter::write_line(const std::string& line) {
  if (!f_) throw std::runtime_error("results file " + path_ + ": a line written after commit");
  errno = 0;
  if (std::fwrite(line.data(), 1, line.size(), f_) != line.size() || std::fputc('\n', f_) == EOF ||
      std::fflush(f_) != 0 || std::ferror(f_))
    fail("write", errno);
}

void ResultsWriter::commit() {
  if (!f_) throw std::runtime_error("results file " + path_ + ": committed twice");
  errno = 0;
  if (std::fflush(f_) != 0 || std::ferror(f_)) fail("write", errno);
  if (!tmp_.empty() && ::fsync(::fileno(f_)) != 0) fail("flush", errno);
  std::FILE* f = f_;
  f_ = nullptr;
  if (std::fclose(f) != 0) fail("close", errno);
  if (tmp_.empty()) {
    committed_ = true;
    return;
  }
  if (::rename(tmp_.c_str(), path_.c_str()) != 0) fail("rename the temporary file onto", errno);
  committed_ = true;
  sync_parent_dir(path_);  // make the rename durable too
}

Interval wilson95(int k, int n) {
  if (n <= 0) return {0, 1};
  const double z = 1.959963984540054, p = static_cast<double>(k) / n, z2 = z * z;
  const double den = 1 + z2 / n, mid = (p + z2 / (2 * n)) / den;
  const double half = z * std::sqrt(p * (1 - p) / n + z2 / (4.0 * n * n)) / den;
  return {std::max(0.0, mid - half), std::min(1.0, mid + half)};
}

Interval bootstrap95(const std::vector<double>& x, int resamples, uint64_t seed) {
  if (x.empty()) return {0, 1};
  nn::Rng rng(seed);
  std::vector<double> means(static_cast<size_t>(resamples));
  for (auto& m : means) {
    double s = 0;
    for (size_t i = 0; i < x.size(); ++i) s += x[rng.next_u64() % x.size()];
    m = s / static_cast<double>(x.size());
  }
  std::sort(means.begin(), means.end());
  auto at = [&](double q) {
    return means[std::min(means.size() - 1, static_cast<size_t>(q * (means.size() - 1) + 0.5))];
  };
  return {at(0.025), at(0.975)};
}

double ChainCell::mean() const {
  if (scores.empty()) return 0;
  double s = 0;
  for (double v : scores) s += v;
  return s / static_cast<double>(scores.size());
}

namespace {
// a chain by the paper's protocol, stage by stage up to its first failure (the episode ended there)
void add_stages(const EpisodeRecord& r, Summary& s) {
  const size_t N = r.tasks.size();
  size_t done = 0;
  while (done < N) {
    StageCell& c = s.chain_stages[r.tasks[done]];
    const bool ok = r.success[done];
    (done == 0 ? c.first_n : c.later_n) += 1;
    (done == 0 ? c.first_ok : c.later_ok) += ok ? 1 : 0;
    if (!ok) {
      ++c.ended;
      break;
    }
    ++done;
  }
  auto& counts = s.stages_done[static_cast<int>(N)];
  counts.resize(N + 1);
  ++counts[done];
}
}  // namespace

std::vector<Summary> summarize(const std::vector<EpisodeRecord>& recs) {
  std::vector<Summary> out;
  auto find = [&](const EpisodeRecord& r) -> Summary& {
    for (auto& s : out)
      if (s.method == r.method && s.param_step == r.param_step && s.param_version == r.param_version &&
          s.starts == r.starts)
        return s;
    Summary s;
    s.method = r.method;
    s.param_version = r.param_version;
    s.param_step = r.param_step;
    s.starts = r.starts;
    out.push_back(std::move(s));
    return out.back();
  };
  for (const auto& r : recs) {
    Summary& s = find(r);
    if (r.lost) {
      ++s.lost;
      continue;
    }
    if (r.kind == EpisodeKind::kMulti) {
      TaskCell& c = s.tasks[r.tasks[0]];
      ++c.n;
      c.ok += r.success[0] ? 1 : 0;
      if (!r.success[0] && !r.other_done.empty())
        for (const auto& t : r.other_done[0]) ++c.failed_did[t];
    } else {
      auto& by_len = r.chain_protocol == "paper" ? s.chains : s.chains_continue;
      ChainCell& c = by_len[static_cast<int>(r.tasks.size())];
      int ok = 0;
      for (bool b : r.success) ok += b ? 1 : 0;
      c.stages_ok += ok;
      c.stages += static_cast<int>(r.success.size());
      c.scores.push_back(static_cast<double>(ok) / static_cast<double>(r.success.size()));
      if (r.chain_protocol == "paper") add_stages(r, s);
    }
  }
  return out;
}

namespace {
// tasks in the paper's (sim::Task) order.
std::vector<std::pair<std::string, TaskCell>> ordered_tasks(const Summary& s) {
  std::vector<std::pair<std::string, TaskCell>> v;
  for (int t = 0; t < sim::kNumTasks; ++t) {
    auto it = s.tasks.find(std::string(sim::task_name(static_cast<sim::Task>(t))));
    if (it != s.tasks.end()) v.push_back(*it);
  }
  return v;
}

// "  failed: grasp_lift 12, push_red 3": the three other tasks most often done in failed episodes.
std::string failed_did_note(const TaskCell& c) {
  std::vector<std::pair<std::string, int>> v(c.failed_did.begin(), c.failed_did.end());
  std::stable_sort(v.begin(), v.end(), [](const auto& a, const auto& b) { return a.second > b.second; });
  std::string note;
  for (size_t i = 0; i < v.size() && i < 3; ++i)
    note += (i ? ", " : "  failed: ") + v[i].first + " " + std::to_string(v[i].second);
  return note;
}
}  // namespace

std::string format_table(const Summary& s) {
  std::ostringstream o;
  char buf[256];
  o << "method " << s.method << "  param_step " << s.param_step;
  if (!s.param_version.empty()) o << "  params " << s.param_version;
  if (s.starts != "neutral") o << "  starts " << s.starts;
  o << "\n";
  std::snprintf(buf, sizeof buf, "%-16s %8s %9s %17s\n", "task", "success", "count", "95% CI (Wilson)");
  o << buf;
  int ok = 0, n = 0;
  double mean = 0;
  const auto tasks = ordered_tasks(s);
  for (const auto& [name, c] : tasks) {
    const Interval ci = wilson95(c.ok, c.n);
    std::snprintf(buf, sizeof buf, "%-16s %7.1f%% %4d/%-4d [%5.1f, %5.1f]", name.c_str(), 100.0 * c.ok / c.n, c.ok, c.n,
                  100 * ci.lo, 100 * ci.hi);
    o << buf << failed_did_note(c) << "\n";
    ok += c.ok;
    n += c.n;
    mean += static_cast<double>(c.ok) / c.n;
  }
  if (n > 0) {
    const Interval ci = wilson95(ok, n);
    // the per-task mean is the paper's Multi-18 figure; the pooled CI equals it with equal counts.
    std::snprintf(buf, sizeof buf, "%-16s %7.1f%% %4d/%-4d [%5.1f, %5.1f]  (mean over %zu tasks)\n", "Multi-18",
                  100.0 * mean / static_cast<double>(tasks.size()), ok, n, 100 * ci.lo, 100 * ci.hi, tasks.size());
    o << buf;
  }
  if (!s.chains.empty()) {
    std::snprintf(buf, sizeof buf, "%-16s %8s %9s %17s %s\n", "chain", "score", "seqs", "95% CI (bootstr.)",
                  "stages done");
    o << buf;
  }
  for (const auto& [len, c] : s.chains) {
    const Interval ci = bootstrap95(c.scores);
    std::snprintf(buf, sizeof buf, "Chain-%-10d %7.1f%% %9zu [%5.1f, %5.1f] %d/%d\n", len, 100 * c.mean(),
                  c.scores.size(), 100 * ci.lo, 100 * ci.hi, c.stages_ok, c.stages);
    o << buf;
  }
  if (!s.chains_continue.empty())
    o << "chains by the continue protocol (stages after a timeout still attempted: NOT the paper's Chain-N):\n";
  for (const auto& [len, c] : s.chains_continue) {
    std::snprintf(buf, sizeof buf, "Chain-%d-continue %6.1f%% %9zu %17s %d/%d\n", len, 100 * c.mean(), c.scores.size(),
                  "", c.stages_ok, c.stages);
    o << buf;
  }
  if (s.lost) o << "lost episodes: " << s.lost << " (evaluator died while running them)\n";
  return o.str();
}

std::string format_chain_stages(const Summary& s) {
  if (s.chains.empty()) return "";
  std::ostringstream o;
  char buf[256];
  o << "chain stages by task (the paper's protocol, Chain-";
  for (auto it = s.chains.begin(); it != s.chains.end(); ++it) o << (it == s.chains.begin() ? "" : "/") << it->first;
  o << " pooled): success as the first stage, at a later stage (the stages before it done), and the sequences "
       "it ended\n";
  std::snprintf(buf, sizeof buf, "%-16s %21s %21s %6s\n", "task", "first stage", "later stage", "ended");
  o << buf;
  auto cell = [](int ok, int n) {
    char c[32];
    if (n == 0) return std::string("-");
    std::snprintf(c, sizeof c, "%5.1f%% %5d/%-5d", 100.0 * ok / n, ok, n);
    return std::string(c);
  };
  for (int t = 0; t < sim::kNumTasks; ++t) {
    const auto it = s.chain_stages.find(std::string(sim::task_name(static_cast<sim::Task>(t))));
    if (it == s.chain_stages.end()) continue;
    const StageCell& c = it->second;
    std::snprintf(buf, sizeof buf, "%-16s %21s %21s %6d\n", it->first.c_str(), cell(c.first_ok, c.first_n).c_str(),
                  cell(c.later_ok, c.later_n).c_str(), c.ended);
    o << buf;
  }
  for (const auto& [len, counts] : s.stages_done) {
    o << "Chain-" << len << " sequences by stages done:";
    for (size_t k = 0; k < counts.size(); ++k) o << (k ? ", " : " ") << k << ": " << counts[k];
    o << "\n";
  }
  return o.str();
}

}  // namespace mcil::eval
