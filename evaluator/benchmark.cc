#include "evaluator/benchmark.h"

#include <algorithm>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

namespace mcil::eval {

std::vector<EpisodeSpec> standard_work_list(bool with_people) {
  const Instructions test = load_instructions("test"), people = load_instructions("people");
  std::vector<std::vector<sim::Task>> chains[5];
  for (int n = 2; n <= 4; ++n)
    chains[n] = stratified_chains(n, StandardBenchmark::kChainSequences, StandardBenchmark::kChainSampleSeed);
  std::vector<EpisodeSpec> out;
  auto add = [&](std::vector<EpisodeSpec> part, uint64_t eval_seed) {
    for (auto& e : part) {
      e.index = static_cast<int>(out.size());
      e.eval_seed = eval_seed;
      out.push_back(std::move(e));
    }
  };
  for (uint64_t seed : StandardBenchmark::kEvalSeeds) {
    BenchmarkOptions bo;
    bo.episodes_per_task = StandardBenchmark::kEpisodesPerTask;
    bo.seed = seed;
    add(make_work_list(bo, test), seed);
    if (with_people) add(make_work_list(bo, people), seed);  // the test row's starts: a paired comparison
    for (int n = 2; n <= 4; ++n) add(make_chain_work(chains[n], test, seed * 10 + static_cast<uint64_t>(n)), seed);
  }
  return out;
}

std::vector<StandardRow> standard_rows(const std::vector<EpisodeRecord>& recs, int* lost) {
  std::map<std::string, StandardRow> rows;
  std::map<std::string, std::map<uint64_t, int>> seqs;  // row -> seed -> sequences
  int n_lost = 0;
  for (const auto& r : recs)
    if (r.starts != "neutral")
      throw std::runtime_error(
          "the standard table is of neutral starts; these results hold episodes with "
          "\"starts\": \"" +
          r.starts + "\" (mcil eval --starts " + r.starts + "): table them with mcil results FILE, without --standard");
  for (const auto& r : recs)
    if (r.method != recs[0].method || r.param_step != recs[0].param_step || r.param_version != recs[0].param_version)
      throw std::runtime_error("the standard table is of one checkpoint; these results hold " + recs[0].method + " " +
                               recs[0].param_version + " step " + std::to_string(recs[0].param_step) + " and " +
                               r.method + " " + r.param_version + " step " + std::to_string(r.param_step));
  for (const auto& r : recs) {
    if (r.lost) {
      ++n_lost;
      continue;
    }
    std::string name;
    if (r.kind == EpisodeKind::kMulti) {
      name = "Multi-18 (" + (r.instruction_set.empty() ? std::string("?") : r.instruction_set) + ")";
    } else {
      name = "Chain-" + std::to_string(r.tasks.size());
      if (r.chain_protocol != "paper") name += " (continue protocol: not the paper's)";
    }
    StandardRow& row = rows[name];
    row.name = name;
    int ok = 0;
    for (bool b : r.success) ok += b ? 1 : 0;
    auto& cell = row.per_seed[r.eval_seed];
    cell.first += ok;
    cell.second += static_cast<int>(r.success.size());
    row.ok += ok;
    row.n += static_cast<int>(r.success.size());
    if (r.kind == EpisodeKind::kChain) {
      ++seqs[name][r.eval_seed];
      row.sequence_scores.push_back(static_cast<double>(ok) / static_cast<double>(r.success.size()));
    }
  }
  for (auto& [name, by_seed] : seqs) {
    int most = 0;
    for (auto& [seed, k] : by_seed) most = std::max(most, k);
    rows[name].sequences = most;
  }
  if (lost) *lost = n_lost;
  // table order: Multi-18 (test) first, the other Multi-18 rows, then chains by length.
  std::vector<StandardRow> out;
  auto take = [&](auto pred) {
    for (auto it = rows.begin(); it != rows.end();)
      if (pred(it->first)) {
        out.push_back(std::move(it->second));
        it = rows.erase(it);
      } else {
        ++it;
      }
  };
  take([](const std::string& n) { return n == "Multi-18 (test)"; });
  take([](const std::string& n) { return n.rfind("Multi-18", 0) == 0; });
  take([](const std::string&) { return true; });  // Chain-2 < Chain-3 < Chain-4 in map order
  return out;
}

Interval StandardRow::interval95() const {
  return sequence_scores.empty() ? wilson95(ok, n) : bootstrap95(sequence_scores);
}

std::string format_standard(const std::vector<StandardRow>& rows) {
  std::vector<uint64_t> seeds;
  for (const auto& r : rows)
    for (const auto& [s, c] : r.per_seed)
      if (std::find(seeds.begin(), seeds.end(), s) == seeds.end()) seeds.push_back(s);
  std::sort(seeds.begin(), seeds.end());
  std::ostringstream o;
  o << "| row |";
  for (uint64_t s : seeds) o << " seed " << s << " |";
  o << " all | 95% interval |\n|---|";
  for (size_t i = 0; i < seeds.size(); ++i) o << "---|";
  o << "---|---|\n";
  char buf[128];
  for (const auto& r : rows) {
    o << "| " << r.name;
    if (r.sequences) o << ", " << r.sequences << " sequences";
    o << " |";
    for (uint64_t s : seeds) {
      auto it = r.per_seed.find(s);
      if (it == r.per_seed.end() || it->second.second == 0) {
        o << " - |";
        continue;
      }
      std::snprintf(buf, sizeof buf, " %.1f%% |", 100.0 * it->second.first / it->second.second);
      o << buf;
    }
    const Interval ci = r.interval95();
    std::snprintf(buf, sizeof buf, " **%.1f%%** (%d/%d%s) | [%.1f, %.1f] |\n", 100 * r.rate(), r.ok, r.n,
                  r.sequences ? " stages" : "", 100 * ci.lo, 100 * ci.hi);
    o << buf;
  }
  return o.str();
}

std::string standard_json(const std::vector<StandardRow>& rows, const std::map<std::string, std::string>& extra) {
  nlohmann::json j;
  for (const auto& [k, v] : extra) j[k] = v;
  j["rows"] = nlohmann::json::array();
  for (const auto& r : rows) {
    nlohmann::json row;
    row["name"] = r.name;
    row["ok"] = r.ok;
    row["n"] = r.n;
    row["rate"] = r.rate();
    const Interval ci = r.interval95();
    row["interval95"] = {ci.lo, ci.hi};
    row["interval"] = r.sequence_scores.empty() ? "wilson over episodes" : "bootstrap over sequences";
    if (r.sequences) row["sequences"] = r.sequences;
    for (const auto& [s, c] : r.per_seed) row["per_seed"][std::to_string(s)] = {c.first, c.second};
    j["rows"].push_back(row);
  }
  return j.dump(1);
}

}  // namespace mcil::eval
