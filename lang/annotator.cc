#include "lang/annotator.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace mcil::lang {

using sim::Task;
namespace S = sim;

namespace {

// --- motion-fact thresholds (state units: m, rad) ---
// the hand must travel 4 cm to count as a reach: below it, play jitter and small adjustments.
constexpr float kHandMove = 0.04f;
// fingers open 0 .. 0.05 each: a change of 1.2 cm in their mean is a deliberate open/close.
constexpr float kFingerMove = 0.012f;
// the block moved if its centre went 2 cm (well above contact jitter, half the sweep-like
// displacements play makes) or it turned 0.15 rad (~9 deg) about z.
constexpr float kBlockMove = 0.02f, kBlockTurn = 0.15f;
// a rotation counts as "turn the block" only if it stayed within 5 cm (else it was moved).
constexpr float kTurnStay = 0.05f;
// door and drawer: 3 cm of slide is a deliberate partial open/close (tasks need 7+ cm).
constexpr float kSlideMove = 0.03f;
// a reach ends within 6 cm of its target and came at least 4 cm closer.
constexpr float kReachNear = 0.06f, kReachGain = 0.04f;

// targets the hand can reach for, from sim/playroom_xml.cc (world frame, m).
void door_handle(const float* s, float* p) {  // cabinet (-0.28, 0.26) + door body (-0.105, -0.1) + handle
  p[0] = -0.385f + s[S::kDoor];
  p[1] = 0.135f;
  p[2] = 0.08f;
}
void drawer_handle(const float* s, float* p) {  // drawer body (0.25, -0.10, -0.085) + bar (0, -0.20, 0.015)
  p[0] = 0.25f;
  p[1] = -0.30f - s[S::kDrawer];
  p[2] = -0.07f;
}
void button(int i, float* p) {  // red, green, blue along x at y 0.26, top at z 0.03
  p[0] = 0.12f + 0.12f * static_cast<float>(i);
  p[1] = 0.26f;
  p[2] = 0.03f;
}

float dist3(const float* a, const float* b) {
  float dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

// angle difference mod pi (the block is symmetric), in [-pi/2, pi/2).
float wrap_half(float a) {
  const float pi = 3.14159265f;
  a = std::fmod(a + pi / 2, pi);
  if (a < 0) a += pi;
  return a - pi / 2;
}

bool resting(S::BlockPlace p) { return p == S::BlockPlace::kFlat || p == S::BlockPlace::kUpright; }

uint64_t mix(uint64_t x) {  // splitmix64 finalizer: decorrelates nearby seeds
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

double uniform(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * (1.0 / 9007199254740992.0); }

// a gripper-only fact to add as a second clause, or "" if the fingers did not move.
std::string_view gripper_fact(const float* a, const float* b) {
  const float df = 0.5f * ((b[S::kFingers] + b[S::kFingers + 1]) - (a[S::kFingers] + a[S::kFingers + 1]));
  if (df >= kFingerMove) return "open_gripper";
  if (df <= -kFingerMove) return "close_gripper";
  return "";
}

// one word with a letter dropped or two neighbours swapped, as fast typing does.
void typo(std::string* text, std::mt19937_64& rng) {
  std::vector<std::pair<size_t, size_t>> words;  // (begin, length) of words of 4+ letters
  for (size_t i = 0; i < text->size();) {
    while (i < text->size() && !std::isalpha(static_cast<unsigned char>((*text)[i]))) ++i;
    size_t b = i;
    while (i < text->size() && std::isalpha(static_cast<unsigned char>((*text)[i]))) ++i;
    if (i - b >= 4) words.emplace_back(b, i - b);
  }
  if (words.empty()) return;
  auto [b, n] = words[rng() % words.size()];
  const size_t k = b + 1 + rng() % (n - 2);  // never the first letter, so the word stays recognizable
  if (rng() & 1)
    text->erase(k, 1);
  else
    std::swap((*text)[k], (*text)[k + 1]);
}

// canonical clauses -> typed text: joiner, politeness, casing, punctuation, rare typos.
std::string decorate(const std::vector<std::string>& clauses, std::mt19937_64& rng, const AnnotatorOptions& opt) {
  const Phrasebook& book = Phrasebook::get();
  std::string s;
  if (uniform(rng) < opt.prefix_prob) s = book.sample_prefix(rng) + " ";
  s += clauses[0];
  for (size_t i = 1; i < clauses.size(); ++i) {
    const std::string j = book.sample_joiner(rng);
    const double u = uniform(rng);
    const char* sep = u < 0.55 ? " " : u < 0.8 ? ", " : u < 0.9 ? "," : ". ";  // ",then" happens
    s += sep + j + " " + clauses[i];
  }
  if (uniform(rng) < opt.suffix_prob) s += " " + book.sample_suffix(rng);
  if (uniform(rng) < opt.typo_prob) typo(&s, rng);
  const double c = uniform(rng);
  if (c < 0.27) {
    s[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(s[0])));
  } else if (c < 0.30) {
    for (char& ch : s) ch = static_cast<char>(std::toupper(static_cast<unsigned char>(ch)));
  }
  const double p = uniform(rng);
  s += p < 0.5 ? "" : p < 0.83 ? "." : p < 0.88 ? "!" : p < 0.94 ? " ." : p < 0.97 ? ".." : ",";
  return s;
}

// what may follow a task as "... then <motion>": moves of the hand and the fingers after the
// task is done. the rest of the task's own motion ("open the drawer then open the drawer a
// little", "rotate the block then turn it a little") reads as a repetition, so it is left out.
bool follows_task(std::string_view m) {
  return m.substr(0, 6) == "reach_" || m == "open_gripper" || m == "close_gripper";
}

}  // namespace

std::string_view annotator_version() { return "mcil-annotator/1"; }

std::vector<Event> find_events(const float* states, int T) {
  std::vector<Event> ev;
  const float* s0 = states;
  const float* last = states + static_cast<size_t>(T - 1) * S::kStateDim;
  for (int t = 0; t < S::kNumTasks; ++t) {
    const Task task = static_cast<Task>(t);
    if (!S::task_valid(task, s0)) continue;
    for (int k = 1; k < T; ++k) {
      if (S::task_success(task, s0, states + static_cast<size_t>(k) * S::kStateDim)) {
        ev.push_back({task, k, S::task_success(task, s0, last)});
        break;
      }
    }
  }
  std::stable_sort(ev.begin(), ev.end(), [](const Event& a, const Event& b) { return a.first_step < b.first_step; });
  return ev;
}

std::string_view motion_label(const float* a, const float* b) {
  // 1. the door or the drawer moved (but not far enough for a task).
  const float dd = b[S::kDoor] - a[S::kDoor], dr = b[S::kDrawer] - a[S::kDrawer];
  if (std::max(std::abs(dd), std::abs(dr)) >= kSlideMove) {
    if (std::abs(dr) >= std::abs(dd)) return dr > 0 ? "open_drawer_slightly" : "close_drawer_slightly";
    return dd > 0 ? "open_sliding_slightly" : "close_sliding_slightly";
  }
  // 2. the block: dropped, held, turned or moved.
  const S::BlockPlace pa = S::block_place(a), pb = S::block_place(b);
  const float bdx = b[S::kBlockPos] - a[S::kBlockPos], bdy = b[S::kBlockPos + 1] - a[S::kBlockPos + 1],
              bdz = b[S::kBlockPos + 2] - a[S::kBlockPos + 2];
  const float bmove = std::sqrt(bdx * bdx + bdy * bdy + bdz * bdz);
  const float turn = std::abs(wrap_half(b[S::kBlockEuler + 2] - a[S::kBlockEuler + 2]));
  if (pa == S::BlockPlace::kHeld && resting(pb)) return "drop_block";
  if (pb == S::BlockPlace::kHeld) return "hold_block";
  if (turn >= kBlockTurn && bmove < kTurnStay && resting(pb)) return "rotate_block";
  if (bmove >= kBlockMove || turn >= kBlockTurn) return "move_block";
  // 3. the hand went to something: the nearest target it ended at.
  float targets[6][3];
  std::copy(a + S::kBlockPos, a + S::kBlockPos + 3, targets[0]);
  door_handle(b, targets[1]);
  drawer_handle(b, targets[2]);
  for (int i = 0; i < 3; ++i) button(i, targets[3 + i]);
  static constexpr std::string_view kReach[6] = {"reach_block",      "reach_door_handle",  "reach_drawer_handle",
                                                 "reach_red_button", "reach_green_button", "reach_blue_button"};
  int best = -1;
  float best_d = kReachNear;
  for (int i = 0; i < 6; ++i) {
    const float d1 = dist3(b + S::kGripperPos, targets[i]), d0 = dist3(a + S::kGripperPos, targets[i]);
    if (d1 < best_d && d0 - d1 >= kReachGain) best = i, best_d = d1;
  }
  if (best >= 0) return kReach[best];
  // 4. where the hand went (x right, y away from the robot, z up), else the fingers, else nothing.
  float d[3];
  for (int i = 0; i < 3; ++i) d[i] = b[S::kGripperPos + i] - a[S::kGripperPos + i];
  const float hand = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
  if (hand >= kHandMove) {
    int ax = 0;
    for (int i = 1; i < 3; ++i)
      if (std::abs(d[i]) > std::abs(d[ax])) ax = i;
    static constexpr std::string_view kDir[3][2] = {
        {"reach_left", "reach_right"}, {"reach_back", "reach_forward"}, {"reach_down", "reach_up"}};
    return kDir[ax][d[ax] > 0 ? 1 : 0];
  }
  if (auto g = gripper_fact(a, b); !g.empty()) return g;
  return "do_nothing";
}

Annotation annotate(const float* states, int T, uint64_t seed, PhraseSet set, const AnnotatorOptions& opt) {
  if (!states || T < 2)
    throw std::invalid_argument("annotate: a window needs at least 2 states, got " + std::to_string(T));
  const Phrasebook& book = Phrasebook::get();
  std::mt19937_64 rng(mix(seed));
  const float* first = states;
  const float* last = states + static_cast<size_t>(T - 1) * S::kStateDim;
  Annotation a;
  a.events = find_events(states, T);
  const bool join = set == PhraseSet::kTrain && uniform(rng) < opt.join_prob;
  if (!a.events.empty()) {
    // the main action: the latest event that still holds at the end (what the goal frame shows),
    // else the latest event.
    const Event* main = &a.events.back();
    for (auto it = a.events.rbegin(); it != a.events.rend(); ++it)
      if (it->holds_at_end) {
        main = &*it;
        break;
      }
    a.label = std::string(S::task_name(main->task));
    a.described = {a.label};
    if (join) {
      const Event* before = nullptr;
      for (const Event& e : a.events)
        if (e.first_step < main->first_step && e.task != main->task) before = &e;
      if (before) {
        a.described.insert(a.described.begin(), std::string(S::task_name(before->task)));
      } else {
        const std::string_view after =
            motion_label(states + static_cast<size_t>(main->first_step) * S::kStateDim, last);
        if (follows_task(after)) a.described.emplace_back(after);
      }
    }
  } else {
    a.label = std::string(motion_label(first, last));
    a.described = {a.label};
    if (join && a.label.substr(0, 6) == "reach_") {
      if (auto g = gripper_fact(first, last); !g.empty()) a.described.emplace_back(g);
    }
  }

  if (set == PhraseSet::kTrain) {
    std::vector<std::string> clauses;
    for (const auto& l : a.described) clauses.push_back(book.sample_train(l, rng));
    a.text = decorate(clauses, rng, opt);
  } else {
    auto task = S::task_from_name(a.label);
    if (!task) {
      a.text = book.sample_train(a.label, rng);
    } else {
      const auto& pool = book.set(set, *task);
      a.text = pool[rng() % pool.size()];
    }
  }
  return a;
}

bool label_agrees(const Annotation& a, const float* states, int T) {
  if (T < 2 || a.described.empty()) return false;
  const float* last = states + static_cast<size_t>(T - 1) * S::kStateDim;
  const std::vector<Event> ev = find_events(states, T);
  auto event_of = [&](std::string_view name) -> const Event* {
    for (const Event& e : ev)
      if (S::task_name(e.task) == name) return &e;
    return nullptr;
  };
  if (std::find(a.described.begin(), a.described.end(), a.label) == a.described.end()) return false;
  if (S::task_from_name(a.label)) {
    for (size_t i = 0; i < a.described.size(); ++i) {
      const std::string& l = a.described[i];
      if (S::task_from_name(l)) {
        if (!event_of(l)) return false;
      } else {
        // a motion clause follows the task clause before it, from that event on.
        if (i == 0 || !S::task_from_name(a.described[i - 1])) return false;
        const Event* e = event_of(a.described[i - 1]);
        if (!follows_task(l) || motion_label(states + static_cast<size_t>(e->first_step) * S::kStateDim, last) != l)
          return false;
      }
    }
    return true;
  }
  // a non-task main label: no task was done, and the clauses say what moved.
  if (!ev.empty() || !is_non_task_label(a.label)) return false;
  if (a.described[0] != motion_label(states, last)) return false;
  for (size_t i = 1; i < a.described.size(); ++i)
    if (a.described[i] != gripper_fact(states, last)) return false;
  return true;
}

}  // namespace mcil::lang
