#include "lang/annotator.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <optional>
#include <random>
#include <stdexcept>
#include <string>
#include <unordered_set>
#include <utility>
#include <vector>

#include "lang/grammar.h"
#include "lang/people.h"
#include "sim/geometry.h"
#include "sim/scene_facts.h"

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

// targets the hand can reach for (sim/scene_facts.h; world frame, m).
void door_handle(const float* s, float* p) {
  p[0] = S::kDoorHandleX0 + s[S::kDoor];
  p[1] = S::kDoorHandleY;
  p[2] = S::kDoorHandleZ;
}
void drawer_handle(const float* s, float* p) {
  p[0] = S::kDrawerHandleX;
  p[1] = S::kDrawerHandleY0 - s[S::kDrawer];
  p[2] = S::kDrawerHandleZ;
}
void button(int i, float* p) {  // red, green, blue along x, at the top of the button
  p[0] = S::button_row_x(i);
  p[1] = S::kButtonY;
  p[2] = S::kButtonTopZ;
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
  if (df >= kFingerMove) return non_task_name(NonTask::kOpenGripper);
  if (df <= -kFingerMove) return non_task_name(NonTask::kCloseGripper);
  return "";
}

// the keys next to each letter on a QWERTY keyboard (same row, and the rows above and below).
std::string_view key_neighbours(char c) {
  static constexpr std::string_view kNear[26] = {
      // a .. z
      "qwsz", "vngh", "xvdf", "sferxc", "wrsd", "dgrtcv", "fhtyvb", "gjyubn", "uojk", "hkuinm", "jliom", "kop",  "njk",
      "bmhj", "ipkl", "ol",   "wa",     "etdf", "adwezx", "ryfg",   "yihj",   "cbfg", "qeas",   "zcsd",  "tugh", "asx"};
  return c >= 'a' && c <= 'z' ? kNear[c - 'a'] : std::string_view();
}

// words a typo must never make: training words (the typo would be another word, maybe of another
// meaning: "closed" for "closer") and OOD-syn synonym words ("closet" for "closer": they must stay
// unseen in training).
bool typo_forbidden(const std::string& w) {
  static const std::unordered_set<std::string> ood = [] {
    const Phrasebook& book = Phrasebook::get();
    std::unordered_set<std::string> out;
    for (const auto& [key, syns] : book.synonyms())
      for (const auto& syn : syns)
        for (auto& x : split_words(syn))
          if (!book.train_words().count(x)) out.insert(x);
    return out;
  }();
  return Phrasebook::get().train_words().count(w) > 0 || ood.count(w) > 0;
}

// one misspelt word of 4+ letters (TypoKind drawn uniformly; another kind if that one has no
// allowed result), as fast typing does. the text is lowercase here (casing comes later).
void typo(std::string* text, std::mt19937_64& rng) {
  std::vector<std::pair<size_t, size_t>> words;  // (begin, length) of words of 4+ letters
  for (size_t i = 0; i < text->size();) {
    while (i < text->size() && !std::isalpha(static_cast<unsigned char>((*text)[i]))) ++i;
    size_t b = i;
    while (i < text->size() && std::isalpha(static_cast<unsigned char>((*text)[i]))) ++i;
    if (i - b >= 4) words.emplace_back(b, i - b);
  }
  if (words.empty()) return;
  const auto [b, n] = words[rng() % words.size()];
  const int first = static_cast<int>(rng() % kNumTypoKinds);
  const std::string w = text->substr(b, n);
  for (int i = 0; i < kNumTypoKinds; ++i) {
    const std::vector<std::string> c = typo_candidates(w, static_cast<TypoKind>((first + i) % kNumTypoKinds));
    if (c.empty()) continue;
    text->replace(b, n, c[rng() % c.size()]);
    return;
  }
}

// every "the" left out of a canonical clause ("open drawer"); a clause of nothing else stays.
std::string drop_articles(const std::string& clause) {
  std::string out;
  for (const auto& w : split_words(clause)) {
    if (w == "the") continue;
    if (!out.empty()) out += ' ';
    out += w;
  }
  return out.empty() ? clause : out;
}

// a doubled space, or the space after a comma or colon left out (", " -> ",").
void spacing(std::string* s, std::mt19937_64& rng) {
  std::vector<size_t> spaces, after_mark;
  for (size_t i = 0; i < s->size(); ++i) {
    if ((*s)[i] != ' ') continue;
    spaces.push_back(i);
    if (i > 0 && ((*s)[i - 1] == ',' || (*s)[i - 1] == ':')) after_mark.push_back(i);
  }
  if (spaces.empty()) return;
  if (!after_mark.empty() && (rng() & 1)) {
    s->erase(after_mark[rng() % after_mark.size()], 1);
  } else {
    s->insert(spaces[rng() % spaces.size()], 1, ' ');
  }
}

// does a lead ("can you", "would you please") or closer ("will you", "ok") make it a question?
bool asks(std::string_view lead) {
  for (std::string_view q : {"can you", "could you", "would you", "will you"})
    if (lead.substr(0, q.size()) == q) return true;
  return false;
}
bool tag_question(std::string_view closer) {
  return closer == "ok" || closer == "okay" || closer == "will you" || closer == "would you";
}

// canonical clauses -> typed text: each decoration of AnnotatorOptions drawn on its own, in this
// order: articles; joiners; suffix; prefix or lead-in; closer; tag or opener; typo; spacing;
// casing; final punctuation (a question mark when it is a question). every random draw is its
// own statement, so the result does not depend on the order a compiler evaluates operands in.
std::string decorate(std::vector<std::string> clauses, std::mt19937_64& rng, const AnnotatorOptions& opt) {
  const Phrasebook& book = Phrasebook::get();
  if (uniform(rng) < opt.drop_article_prob)
    for (auto& c : clauses) c = drop_articles(c);
  std::string s = clauses[0];
  for (size_t i = 1; i < clauses.size(); ++i) {
    const std::string j = book.sample_joiner(rng);
    const double u = uniform(rng);
    const char* sep = u < 0.55 ? " " : u < 0.8 ? ", " : u < 0.9 ? "," : ". ";  // ",then" happens
    s += sep + j + " " + clauses[i];
  }
  if (uniform(rng) < opt.suffix_prob) s += " " + book.sample_suffix(rng);
  bool question_words = false;
  const double l = uniform(rng);
  if (l < opt.prefix_prob + opt.lead_in_prob) {
    const std::string lead = l < opt.prefix_prob ? book.sample_prefix(rng) : book.sample_filler(Filler::kLeadIn, rng);
    question_words = asks(lead);
    s = lead + " " + s;
  }
  if (uniform(rng) < opt.closer_prob) {
    const std::string c = book.sample_filler(Filler::kCloser, rng);
    const double u = uniform(rng);
    s += (u < 0.5 ? " " : u < 0.85 ? ", " : " - ") + c;  // " - ": the request, then an afterthought
    question_words = question_words || tag_question(c);
  }
  const double f = uniform(rng);
  if (f < opt.tag_prob) {
    const std::string tag = book.sample_filler(Filler::kTag, rng);
    const double u = uniform(rng);
    s = tag + (u < 0.6 ? ": " : u < 0.85 ? " - " : ", ") + s;
  } else if (f < opt.tag_prob + opt.opener_prob) {
    const std::string op = book.sample_filler(Filler::kOpener, rng);
    const double u = uniform(rng);
    s = op + (u < 0.45 ? ", " : u < 0.8 ? " " : u < 0.88 ? "! " : u < 0.95 ? "... " : " - ") + s;
  }
  if (uniform(rng) < opt.typo_prob) typo(&s, rng);
  if (uniform(rng) < opt.spacing_prob) spacing(&s, rng);
  const double c = uniform(rng);
  if (c < 0.27) {
    s[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(s[0])));
  } else if (c < 0.30) {
    for (char& ch : s) ch = static_cast<char>(std::toupper(static_cast<unsigned char>(ch)));
  }
  const bool question = uniform(rng) < (question_words ? opt.asked_question_prob : opt.question_prob);
  const double p = uniform(rng);
  if (question) {
    s += p < 0.8 ? "?" : p < 0.9 ? "??" : p < 0.95 ? " ?" : "?!";
  } else {
    s += p < 0.45   ? ""
         : p < 0.75 ? "."
         : p < 0.8  ? "!"
         : p < 0.85 ? " ."
         : p < 0.88 ? ".."
         : p < 0.92 ? "..."
         : p < 0.95 ? "!!"
         : p < 0.98 ? ","
                    : "!!!";
  }
  return s;
}

// is this typed text a line of the held-out people set (lang/people.h), compared canonically?
bool is_people_line(const std::string& text) {
  static const std::unordered_set<std::string> lines = [] {
    std::unordered_set<std::string> out;
    for (int t = 0; t < S::kNumTasks; ++t)
      for (const auto& p : people_instructions(static_cast<Task>(t))) out.insert(canonicalize(p));
    return out;
  }();
  return lines.count(canonicalize(text)) > 0;
}

// what may follow a task as "... then <motion>": moves of the hand and the fingers after the
// task is done. the rest of the task's own motion ("open the drawer then open the drawer a
// little", "rotate the block then turn it a little") reads as a repetition, so it is left out.
bool follows_task(std::string_view m) {
  const std::optional<NonTask> l = non_task_from_name(m);
  return l && (is_reach(*l) || *l == NonTask::kOpenGripper || *l == NonTask::kCloseGripper);
}

}  // namespace

std::string_view annotator_version() { return "mcil-annotator/2"; }

std::vector<std::string> typo_candidates(std::string_view w, TypoKind kind) {
  std::vector<std::string> out;
  const size_t n = w.size();
  if (n < 4) return out;
  const std::string s(w);
  switch (kind) {
    case TypoKind::kDrop:  // "drawer" -> "drwer"
      for (size_t k = 1; k + 1 < n; ++k) out.push_back(s.substr(0, k) + s.substr(k + 1));
      break;
    case TypoKind::kSwap:  // "drawer" -> "darwer"
      for (size_t k = 1; k + 1 < n; ++k) {
        std::string t = s;
        std::swap(t[k], t[k + 1]);
        out.push_back(std::move(t));
      }
      break;
    case TypoKind::kDouble:  // "drawer" -> "drawwer"
      for (size_t k = 1; k < n; ++k) {
        std::string t = s;
        t.insert(k, 1, s[k]);
        out.push_back(std::move(t));
      }
      break;
    case TypoKind::kNeighbourKey:  // "drawer" -> "drawrr"
      for (size_t k = 1; k < n; ++k)
        for (char c : key_neighbours(s[k])) {
          std::string t = s;
          t[k] = c;
          out.push_back(std::move(t));
        }
      break;
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  // a swap of two equal letters changes nothing; the rest must stay unknown words.
  std::erase_if(out, [&](const std::string& t) { return t == s || typo_forbidden(t); });
  return out;
}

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
    if (std::abs(dr) >= std::abs(dd))
      return non_task_name(dr > 0 ? NonTask::kOpenDrawerSlightly : NonTask::kCloseDrawerSlightly);
    return non_task_name(dd > 0 ? NonTask::kOpenSlidingSlightly : NonTask::kCloseSlidingSlightly);
  }
  // 2. the block: dropped, held, turned or moved.
  const S::BlockPlace pa = S::block_place(a), pb = S::block_place(b);
  const float bdx = b[S::kBlockPos] - a[S::kBlockPos], bdy = b[S::kBlockPos + 1] - a[S::kBlockPos + 1],
              bdz = b[S::kBlockPos + 2] - a[S::kBlockPos + 2];
  const float bmove = std::sqrt(bdx * bdx + bdy * bdy + bdz * bdz);
  const float turn = std::abs(S::wrap_half(b[S::kBlockEuler + 2] - a[S::kBlockEuler + 2]));
  if (pa == S::BlockPlace::kHeld && resting(pb)) return non_task_name(NonTask::kDropBlock);
  if (pb == S::BlockPlace::kHeld) return non_task_name(NonTask::kHoldBlock);
  if (turn >= kBlockTurn && bmove < kTurnStay && resting(pb)) return non_task_name(NonTask::kRotateBlock);
  if (bmove >= kBlockMove || turn >= kBlockTurn) return non_task_name(NonTask::kMoveBlock);
  // 3. the hand went to something: the nearest target it ended at.
  float targets[6][3];
  std::copy(a + S::kBlockPos, a + S::kBlockPos + 3, targets[0]);
  door_handle(b, targets[1]);
  drawer_handle(b, targets[2]);
  for (int i = 0; i < 3; ++i) button(i, targets[3 + i]);
  static constexpr NonTask kReach[6] = {NonTask::kReachBlock,        NonTask::kReachDoorHandle,
                                        NonTask::kReachDrawerHandle, NonTask::kReachRedButton,
                                        NonTask::kReachGreenButton,  NonTask::kReachBlueButton};
  int best = -1;
  float best_d = kReachNear;
  for (int i = 0; i < 6; ++i) {
    const float d1 = S::dist3(b + S::kGripperPos, targets[i]), d0 = S::dist3(a + S::kGripperPos, targets[i]);
    if (d1 < best_d && d0 - d1 >= kReachGain) best = i, best_d = d1;
  }
  if (best >= 0) return non_task_name(kReach[best]);
  // 4. where the hand went (x right, y away from the robot, z up), else the fingers, else nothing.
  float d[3];
  for (int i = 0; i < 3; ++i) d[i] = b[S::kGripperPos + i] - a[S::kGripperPos + i];
  const float hand = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
  if (hand >= kHandMove) {
    int ax = 0;
    for (int i = 1; i < 3; ++i)
      if (std::abs(d[i]) > std::abs(d[ax])) ax = i;
    static constexpr NonTask kDir[3][2] = {{NonTask::kReachLeft, NonTask::kReachRight},
                                           {NonTask::kReachBack, NonTask::kReachForward},
                                           {NonTask::kReachDown, NonTask::kReachUp}};
    return non_task_name(kDir[ax][d[ax] > 0 ? 1 : 0]);
  }
  if (auto g = gripper_fact(a, b); !g.empty()) return g;
  return non_task_name(NonTask::kDoNothing);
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
    const std::optional<NonTask> l = non_task_from_name(a.label);
    if (join && l && is_reach(*l)) {
      if (auto g = gripper_fact(first, last); !g.empty()) a.described.emplace_back(g);
    }
  }

  if (set == PhraseSet::kTrain) {
    std::vector<std::string> clauses;
    for (const auto& l : a.described) clauses.push_back(book.sample_train(l, rng));
    a.text = decorate(clauses, rng, opt);
    // the people set measures what the annotator does not write: never one of its lines. a single
    // undecorated clause is never one (people_test), so a fresh decoration practically always
    // ends this; after 16 the text is kept rather than loop.
    for (int tries = 0; opt.avoid_people_lines && tries < 16 && is_people_line(a.text); ++tries)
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
