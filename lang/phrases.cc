#include "lang/phrases.h"

#include <algorithm>
#include <map>
#include <stdexcept>
#include <unordered_set>

#include "lang/grammar.h"

namespace mcil::lang {

using sim::Task;

std::optional<NonTask> non_task_from_name(std::string_view l) {
  for (int i = 0; i < kNumNonTask; ++i)
    if (kNonTaskLabels[i] == l) return static_cast<NonTask>(i);
  return std::nullopt;
}

bool is_non_task_label(std::string_view l) { return non_task_from_name(l).has_value(); }

std::string_view phrase_set_name(PhraseSet s) {
  switch (s) {
    case PhraseSet::kTrain:
      return "train";
    case PhraseSet::kTest:
      return "test";
    case PhraseSet::kOodSyn:
      return "ood_syn";
  }
  return "?";
}

std::optional<PhraseSet> phrase_set_from_name(std::string_view n) {
  for (PhraseSet s : {PhraseSet::kTrain, PhraseSet::kTest, PhraseSet::kOodSyn})
    if (phrase_set_name(s) == n) return s;
  return std::nullopt;
}

std::string canonicalize(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  bool space = true;  // suppresses leading and repeated spaces
  for (char c : text) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
    if (c == '.' || c == ',' || c == '!' || c == '?' || c == ';' || c == ':' || c == '"' || c == ' ' || c == '\t' ||
        c == '\n' || c == '\r') {
      if (!space) out.push_back(' ');
      space = true;
      continue;
    }
    out.push_back(c);
    space = false;
  }
  if (!out.empty() && out.back() == ' ') out.pop_back();
  return out;
}

namespace {

// --- the grammar. classes first, then one list of templates per task and non-task label. ---
// words listed in kSynonyms below must never appear here (checked when the phrasebook is built).

const std::pair<const char*, const char*> kClasses[] = {
    {"block", "(block|object|cube)"},
    {"table", "(table|desk)"},
    {"door", "(door|sliding door|cabinet door)"},
    {"shelf", "(shelf|cabinet)"},
    {"drawer", "(drawer|desk drawer|bottom drawer)"},
    {"hand", "(your hand|your arm|the gripper|your gripper|the hand|the arm)"},
    {"fingers", "(your hand|the gripper|your gripper|your fingers)"},
    // the door slides along +x (sim/playroom_xml.cc): to the right opens it.
    {"door_open_dir", "right"},
    {"door_close_dir", "left"},
    {"fully", "(all the way|completely|fully)"},
    {"bit", "(a little|a bit|slightly|a little bit)"},
    {"push_verb", "(push|press|tap)"},
    {"adv", "(slowly|gently|carefully|quickly)"},
};

struct Templates {
  const char* label;
  std::vector<const char*> t;
};

// {C} and {D} are filled per task (colour, direction) by expand_params().
const Templates kTaskTemplates[] = {
    {"open_sliding",
     {"[{adv}] (open|slide open|pull open|push open) the {door}", "(slide|move|push|pull|drag) the {door} open",
      "(slide|move|push) the {door} [over] to the {door_open_dir}", "open the {shelf} [door]",
      "open the {door} {fully}", "[slowly] (slide|move) the {door} to the {door_open_dir} [to open it]",
      "grab the door handle and (slide|pull|push) it (open|to the {door_open_dir})"}},
    {"close_sliding",
     {"[{adv}] (close|slide closed|push closed) the {door}", "(slide|move|push) the {door} (closed|back)",
      "(slide|move|push) the {door} [over] to the {door_close_dir}", "close the {shelf} [door]",
      "close the {door} {fully}", "[slowly] (slide|move) the {door} to the {door_close_dir} [to close it]",
      "grab the door handle and (slide|pull|push) it (closed|to the {door_close_dir})"}},
    {"open_drawer",
     {"[{adv}] (open|pull open|slide open|pull out) the {drawer}", "(pull|drag|slide) the {drawer} (open|out) [{adv}]",
      "pull [on] the drawer handle", "open the {drawer} {fully}",
      "(grab|grasp) the drawer handle and pull [it] (open|out)", "pull the {drawer} (towards you|back|toward yourself)",
      "(grab|grasp|hold) the {drawer} and pull it [open|out]"}},
    {"close_drawer",
     {"[{adv}] (close|push closed|push in|slide closed) the {drawer}",
      "(push|slide) the {drawer} (closed|in|back in) [{adv}]", "close the {drawer} {fully}",
      "push the drawer handle [in|back in]", "push the {drawer} (away from you|back)"}},
    {"grasp_flat",
     {"(grasp|grab|pick up|lift) the {block}", "(grasp|grab|pick up|lift) the {block} lying flat",
      "(pick|lift) the {block} up [from the {table}|off the {table}]",
      "(grasp|grab|pick up|lift) the {block} (from|off) the {table}", "pick up the {block} and (lift|hold) it [up]",
      "(grasp|grab) the {block} and lift it [up|off the {table}]", "(grasp|grab|pick up) the flat {block}"}},
    {"grasp_lift",
     {"(take|pick|grab|lift) the {block} out of the {drawer}",
      "(grasp|grab|pick up) the {block} (from|in) the {drawer} and (place|put|drop) it on the {table}",
      "(move|put|place) the {block} from the {drawer} (onto|to|on) the {table}",
      "lift the {block} out of the {drawer} [and put it on the {table}]",
      "[{adv}] get the {block} out of the {drawer}"}},
    {"grasp_upright",
     {"(grasp|grab|pick up|lift) the (upright|standing) {block}",
      "(grasp|grab|pick up) the {block} standing (up|upright)", "(pick|lift) the (upright|standing) {block} up",
      "(grasp|grab) the {block} (that is|that's) (upright|standing up)",
      "pick up the {block} while it is (upright|standing)"}},
    {"knock",
     {"(knock|push) (over|down) the [upright|standing] {block}",
      "(knock|push) the [upright|standing] {block} (over|down)", "make the {block} fall (over|down)",
      "[{adv}] (knock|push) over the {block} [on the {table}]", "(knock|push|lay) the {block} (onto|on) its side"}},
    {"pull_out_shelf",
     {"(take|pull|drag|get) the {block} out of the {shelf}", "(pull|drag|slide) the {block} (from|off) the {shelf}",
      "[{adv}] remove the {block} from the {shelf}",
      "(pull|drag|slide) the {block} out [of the {shelf}] [onto the {table}]",
      "(grab|grasp) the {block} (from|in) the {shelf} and (pull|drag) it out"}},
    {"put_in_shelf",
     {"(put|place|push|slide|drop) the {block} (in|into|inside|on) the {shelf}",
      "[{adv}] put the {block} (back|away) in the {shelf}", "(move|push|slide) the {block} into the {shelf}",
      "(pick up|grab) the {block} and (put|place) it (in|on) the {shelf}"}},
    {"push_red", {}},
    {"push_green", {}},
    {"push_blue", {}},
    {"rotate_left", {}},
    {"rotate_right", {}},
    {"sweep",
     {"(sweep|push|drag|slide) the {block} into the {drawer}",
      "(sweep|push) the {block} off the {table} into the {drawer}", "drop the {block} (in|into) the {drawer}",
      "(push|sweep) the {block} (in|inside) the {drawer}", "[{adv}] put the {block} in the {drawer}"}},
    {"sweep_left", {}},
    {"sweep_right", {}},
};

// shared by the three buttons; {C} is the colour.
const std::vector<const char*> kButtonTemplates = {
    "[{adv}] {push_verb} the {C} button [once|down]",
    "press (on|down on) the {C} button",
    "click the {C} button",
    "(turn the {C} light on|make the {C} light (turn on|come on)|light up the {C} light)",
    "(reach over|go) and (push|press) the {C} button",
    "(push|press) the {C} button (with the gripper|with your hand)",
    "(push|press) (down|in) the {C} button",
    "(push|press) the {C} button and [then] (release|let go of) it",
    "turn on the {C} light",
    "(push|press) the button (that turns on|for) the {C} light",
    "{push_verb} the {C} one",
};
// rotate_left/right; {D} the direction, {W} its turning sense seen from above.
const std::vector<const char*> kRotateTemplates = {
    "[{adv}] (rotate|turn) the {block} [90 degrees] (to the {D}|{D})",
    "[{adv}] (rotate|turn) the {block} {W}",
    "(grab|grasp) the {block} and (rotate|turn) it (to the {D}|{D})",
    "(rotate|turn) the {block} a quarter turn to the {D}",
    "give the {block} a turn to the {D}",
};
// sweep_left/right.
const std::vector<const char*> kSweepSideTemplates = {
    "[{adv}] (sweep|push|slide|drag|move) the {block} (to the {D}|{D})",
    "sweep the {block} [over] to the {D} [side]",
    "push the {block} [over] to the {D} [side]",
    "(sweep|slide) the {block} (across|along) the {table} to the {D}",
};

// the training phrasings of each non-task behaviour, in NonTask order.
struct NonTaskTemplates {
  NonTask label;
  std::vector<const char*> t;
};
const NonTaskTemplates kNonTaskTemplates[] = {
    {NonTask::kReachLeft,
     {"move {hand} (to the left|left)", "(go|reach|move) (left|to the left)", "move {hand} {bit} to the left",
      "slide {hand} to the left"}},
    {NonTask::kReachRight,
     {"move {hand} (to the right|right)", "(go|reach|move) (right|to the right)", "move {hand} {bit} to the right",
      "slide {hand} to the right"}},
    {NonTask::kReachForward,
     {"move {hand} (forward|forwards|away from you|ahead)", "(go|reach) (forward|forwards)", "push {hand} forward",
      "move {hand} {bit} forward"}},
    {NonTask::kReachBack,
     {"move {hand} (back|backward|backwards|towards you|closer)", "(go|pull) back", "pull {hand} back",
      "move {hand} {bit} back"}},
    {NonTask::kReachUp,
     {"move {hand} (up|upwards|higher)", "lift {hand} [up]", "(go|reach) up", "move {hand} {bit} up"}},
    {NonTask::kReachDown,
     {"move {hand} (down|downwards|lower)", "lower {hand}", "(go|reach) down", "move {hand} {bit} down"}},
    {NonTask::kOpenGripper,
     {"open {fingers}", "[slightly] open your hand", "(release|let go)", "spread your fingers",
      "release your fingers"}},
    {NonTask::kCloseGripper,
     {"close {fingers}", "slightly close your hand", "make a fist", "pinch your fingers [together]",
      "squeeze your fingers"}},
    {NonTask::kReachBlock,
     {"reach for the {block}", "(move|go) [your hand] (to|towards) the {block}", "go to the {block}",
      "hover over the {block}", "approach the {block}"}},
    {NonTask::kMoveBlock,
     {"move the {block} [a little|a bit|slightly|around]", "push the {block} [a little|a bit]",
      "(fiddle|play) with the {block}"}},
    {NonTask::kRotateBlock, {"(turn|rotate) the {block} {bit}"}},
    {NonTask::kHoldBlock,
     {"hold the {block} (up|in the air|up high)", "keep holding the {block}", "carry the {block} [around]"}},
    {NonTask::kDropBlock,
     {"drop the {block}", "let go of the {block}", "release the {block}", "put the {block} down",
      "drop the {block} (on|onto) the {table}", "place the {block} on [top of] the {table}"}},
    {NonTask::kOpenDrawerSlightly,
     {"slightly (open|pull) the {drawer}", "(open|pull) the {drawer} {bit}",
      "(open|pull out) the {drawer} (partway|halfway)"}},
    {NonTask::kCloseDrawerSlightly,
     {"slightly (close|push) the {drawer}", "(close|push) the {drawer} {bit}",
      "(close|push in) the {drawer} (partway|halfway)"}},
    {NonTask::kOpenSlidingSlightly,
     {"slightly open the {door}", "(open|slide open) the {door} {bit}",
      "(slide|move) the {door} {bit} to the {door_open_dir}"}},
    {NonTask::kCloseSlidingSlightly,
     {"slightly close the {door}", "(close|slide closed) the {door} {bit}",
      "(slide|move) the {door} {bit} to the {door_close_dir}"}},
    {NonTask::kReachDoorHandle,
     {"(reach for|go to|move your hand (to|towards)) the door handle", "go (grasp|grab) the door handle",
      "(grab|grasp|hold) the door handle"}},
    {NonTask::kReachDrawerHandle,
     {"(reach for|go to|move your hand (to|towards)) the drawer handle", "go (grasp|grab) the drawer handle",
      "(grab|grasp|hold) the drawer handle"}},
    {NonTask::kReachRedButton, {"(reach for|go to|move your hand (to|towards)|hover over) the red button"}},
    {NonTask::kReachGreenButton, {"(reach for|go to|move your hand (to|towards)|hover over) the green button"}},
    {NonTask::kReachBlueButton, {"(reach for|go to|move your hand (to|towards)|hover over) the blue button"}},
    {NonTask::kDoNothing,
     {"do nothing", "stay still", "(don't|do not) move", "wait", "hold still", "stay (where you are|put|there)",
      "nothing", "just wait [there]", "(stop|pause)", "remain still", "keep still"}},
};
static_assert(static_cast<int>(std::size(kNonTaskTemplates)) == kNumNonTask, "one template entry per NonTask");

const char* kPrefix = "(please|now|ok|okay|go and|try to|can you|could you|i want you to|you should|just)";
const char* kSuffix = "(please|now|for me|again|quickly|slowly|gently|carefully)";
const char* kJoiner = "(then|and then|and|after that|and after that|next)";

// the annotator's other filler (Filler, annotator.h), the kinds of thing people put around a
// request. not part of grammar_makes(). their words become training words, so none may be an
// OOD-syn synonym (checked below); they avoid words with a task meaning (directions, objects,
// "wait", "stop", "next"; of the task verbs only "make sure to" and "go ahead").
// indexed by Filler.
const char* const kFillers[kNumFillers] = {
    // kOpener: an interjection or an address in front, then ", ", " ", "! ", "... " or " - ".
    "(hey|hey robot|hi|hi robot|hello|hello robot|robot|alright|alright robot|so|ok so|okay so|um|umm|hmm|well|oh|"
    "yo|listen|excuse me)",
    // kLeadIn: leads straight into the verb, instead of a politeness prefix.
    "(go ahead and|i need you to|i'd like you to|would you|will you|let's|now let's|you can|you could|time to|"
    "make sure to|remember to|be sure to|try and|help me|kindly|can you please|could you please|would you please|"
    "please just)",
    // kCloser: after everything, after " ", ", " or " - ".
    "(thanks|thank you|thanks robot|thank you robot|thx|ty|cheers|if you can|if you could|when you can|"
    "when you're ready|as soon as you can|for me thanks|ok|okay|will you|would you|robot|real quick|asap|no rush|"
    "go ahead|please and thank you)",
    // kTag: a framing label in front, then ": ", " - " or ", ".
    "(task|new task|your task|goal|your goal|this time|instruction|command|job for you|here's one|request)",
};

// out-of-training synonyms for OOD-syn: keys are 1 or 2 words of test text. none of the
// synonym words may occur in any training text (checked at build time and in tests).
const std::vector<std::pair<std::string, std::vector<std::string>>> kSynonyms = {
    {"block", {"brick", "cuboid"}},
    {"object", {"item", "toy"}},
    {"cube", {"brick", "dice"}},
    {"drawer", {"compartment", "tray"}},
    {"door", {"panel", "gate"}},
    {"shelf", {"cupboard", "rack"}},
    {"cabinet", {"closet", "cupboard"}},
    {"table", {"countertop", "workbench"}},
    {"desk", {"workbench", "countertop"}},
    {"button", {"switch", "pushbutton"}},
    {"red", {"scarlet", "crimson"}},
    {"green", {"emerald", "lime"}},
    {"blue", {"azure", "navy"}},
    {"light", {"lamp"}},
    {"open the", {"unlatch the"}},
    {"close the", {"shut the", "seal the"}},
    {"push the", {"shove the", "nudge the"}},
    {"press", {"depress", "hit"}},
    {"tap", {"poke"}},
    {"grasp", {"seize", "clutch"}},
    {"grab", {"snatch", "seize"}},
    {"pick", {"scoop", "snatch"}},
    {"lift", {"raise", "hoist"}},
    {"rotate", {"spin", "swivel"}},
    {"turn on", {"activate", "illuminate"}},
    {"turn", {"twist", "swivel"}},
    {"sweep", {"brush", "swipe"}},
    {"drag", {"haul", "tug"}},
    {"pull", {"yank", "tug"}},
    {"knock", {"topple", "tip"}},
    {"put", {"deposit", "stow"}},
    {"place", {"deposit", "stow"}},
    {"take", {"fetch", "retrieve"}},
    {"get", {"fetch", "retrieve"}},
    {"remove", {"extract"}},
    {"slide", {"glide", "shift"}},
    {"move", {"shift", "relocate"}},
    {"to the left", {"leftwards"}},
    {"to the right", {"rightwards"}},
    {"left", {"leftwards"}},
    {"right", {"rightwards"}},
    {"counterclockwise", {"anticlockwise"}},
    {"upright", {"vertical", "erect"}},
    {"drop", {"dump", "plop"}},
    {"handle", {"knob"}},
};

uint64_t fnv1a(std::string_view s) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return h;
}

std::string replace_all(std::string s, const std::string& from, const std::string& to) {
  for (size_t p = s.find(from); p != std::string::npos; p = s.find(from, p + to.size())) s.replace(p, from.size(), to);
  return s;
}

// the task templates with {C}, {D}, {W} filled for the parameterized tasks.
std::vector<std::string> task_templates(int t) {
  const Templates& T = kTaskTemplates[t];
  std::vector<std::string> out(T.t.begin(), T.t.end());
  auto fill = [&](const std::vector<const char*>& src, std::initializer_list<std::pair<const char*, const char*>> kv) {
    for (const char* s : src) {
      std::string x = s;
      for (auto& [k, v] : kv) x = replace_all(x, k, v);
      out.push_back(x);
    }
  };
  switch (static_cast<Task>(t)) {
    case Task::kPushRed:
      fill(kButtonTemplates, {{"{C}", "red"}});
      break;
    case Task::kPushGreen:
      fill(kButtonTemplates, {{"{C}", "green"}});
      break;
    case Task::kPushBlue:
      fill(kButtonTemplates, {{"{C}", "blue"}});
      break;
    case Task::kRotateLeft:
      fill(kRotateTemplates, {{"{D}", "left"}, {"{W}", "counterclockwise"}});
      break;
    case Task::kRotateRight:
      fill(kRotateTemplates, {{"{D}", "right"}, {"{W}", "clockwise"}});
      break;
    case Task::kSweepLeft:
      fill(kSweepSideTemplates, {{"{D}", "left"}});
      break;
    case Task::kSweepRight:
      fill(kSweepSideTemplates, {{"{D}", "right"}});
      break;
    default:
      break;
  }
  return out;
}

std::string alternatives(const std::vector<std::string>& ts) {
  std::string r = "(";
  for (size_t i = 0; i < ts.size(); ++i) r += (i ? "|" : "") + ts[i];
  return r + ")";
}

}  // namespace

struct Phrasebook::Rules {
  Grammar g;
  std::map<std::string, int, std::less<>> label_rule;  // task names and non-task labels
  int prefix = -1, suffix = -1, joiner = -1;
  int filler[kNumFillers] = {-1, -1, -1, -1};
  std::vector<std::string> filler_list[kNumFillers];  // every expansion of each, sorted
  std::unordered_set<std::string> held_out;           // test-only phrasings of every task
  std::unordered_set<std::string> clauses;            // every phrasing of every label
  std::vector<std::string> prefixes, suffixes;
};

Phrasebook::Phrasebook() {
  auto rules = std::make_shared<Rules>();
  Grammar& g = rules->g;
  for (auto& [name, tmpl] : kClasses) g.define(name, tmpl);
  for (int t = 0; t < sim::kNumTasks; ++t) {
    // labels are sim::task_name() in Task order (checked by tests/lang against the sim).
    rules->label_rule[kTaskTemplates[t].label] = g.add_rule(alternatives(task_templates(t)));
  }
  non_task_.resize(kNumNonTask);
  for (int i = 0; i < kNumNonTask; ++i) {
    const NonTaskTemplates& T = kNonTaskTemplates[i];
    if (static_cast<int>(T.label) != i) throw std::logic_error("phrasebook: non-task table out of order");
    int id = g.add_rule(alternatives(std::vector<std::string>(T.t.begin(), T.t.end())));
    rules->label_rule[std::string(non_task_name(T.label))] = id;
    non_task_[i] = g.expand_all(id);
  }
  rules->prefix = g.add_rule(kPrefix);
  rules->suffix = g.add_rule(kSuffix);
  rules->joiner = g.add_rule(kJoiner);
  // rules added after the task rules never change what those sample (each rule has its own tree).
  for (int k = 0; k < kNumFillers; ++k) rules->filler[k] = g.add_rule(kFillers[k]);
  synonyms_ = kSynonyms;

  for (int t = 0; t < sim::kNumTasks; ++t) {
    const int id = rules->label_rule.at(kTaskTemplates[t].label);
    std::vector<std::string> all = g.expand_all(id);
    // held out for test: the phrasings with the smallest hashes (a fixed pseudo-random ~14%).
    std::vector<std::pair<uint64_t, std::string>> by_hash;
    for (auto& s : all) by_hash.emplace_back(fnv1a(s), s);
    std::sort(by_hash.begin(), by_hash.end());
    const size_t n_held = std::max<size_t>(kTestPerTask - kTestFromTrain, all.size() * 14 / 100);
    if (all.size() < n_held + kTestFromTrain + 10)
      throw std::logic_error(std::string("phrasebook: task ") + kTaskTemplates[t].label + " has only " +
                             std::to_string(all.size()) + " phrasings");
    std::unordered_set<std::string> held;
    for (size_t i = 0; i < n_held; ++i) held.insert(by_hash[i].second);
    for (auto& s : all) (held.count(s) ? held_out_[t] : train_[t]).push_back(s);  // both stay sorted

    // test = 20 training phrasings as an annotator would write them (grammar sampling, so the
    // common forms), plus 7 held-out ones; then shuffled.
    std::mt19937_64 rng(0x5eed0000ull + t);
    std::vector<std::string> from_train;
    std::unordered_set<std::string> seen;
    for (int tries = 0; tries < 200000 && static_cast<int>(from_train.size()) < kTestFromTrain; ++tries) {
      std::string s = g.sample(id, rng);
      if (held.count(s) || !seen.insert(s).second) continue;
      from_train.push_back(s);
    }
    for (size_t i = 0; i < train_[t].size() && static_cast<int>(from_train.size()) < kTestFromTrain; ++i)
      if (seen.insert(train_[t][i]).second) from_train.push_back(train_[t][i]);
    std::vector<std::string> ho = held_out_[t];
    std::shuffle(ho.begin(), ho.end(), rng);
    test_[t] = from_train;
    test_[t].insert(test_[t].end(), ho.begin(), ho.begin() + (kTestPerTask - kTestFromTrain));
    std::shuffle(test_[t].begin(), test_[t].end(), rng);
    for (auto& s : held) rules->held_out.insert(s);
  }

  // every word of training text: training phrasings, non-task phrasings, decorations.
  auto add_words = [&](const std::string& s) {
    for (auto& w : split_words(s)) train_words_.insert(w);
  };
  for (auto& v : train_)
    for (auto& s : v) add_words(s);
  for (auto& v : non_task_)
    for (auto& s : v) add_words(s);
  for (int id : {rules->prefix, rules->suffix, rules->joiner})
    for (auto& s : g.expand_all(id)) add_words(s);
  for (int k = 0; k < kNumFillers; ++k) {
    rules->filler_list[k] = g.expand_all(rules->filler[k]);
    for (auto& s : rules->filler_list[k]) add_words(s);
  }
  for (int t = 0; t < sim::kNumTasks; ++t) {
    rules->clauses.insert(train_[t].begin(), train_[t].end());
    rules->clauses.insert(held_out_[t].begin(), held_out_[t].end());
  }
  for (auto& v : non_task_) rules->clauses.insert(v.begin(), v.end());
  rules->prefixes = g.expand_all(rules->prefix);
  rules->suffixes = g.expand_all(rules->suffix);
  // a synonym may keep words of its key ("open the" -> "unlatch the"); its other words are new.
  for (auto& [key, syns] : synonyms_) {
    const std::vector<std::string> kw = split_words(key);
    for (auto& s : syns)
      for (auto& w : split_words(s))
        if (train_words_.count(w) && std::find(kw.begin(), kw.end(), w) == kw.end())
          throw std::logic_error("phrasebook: OOD synonym '" + s + "' of '" + key + "' occurs in training text");
  }

  for (int t = 0; t < sim::kNumTasks; ++t) {
    std::set<std::string> u;
    for (auto& s : test_[t])
      for (auto& v : synonym_variants(s, synonyms_)) u.insert(v);
    ood_[t].assign(u.begin(), u.end());
  }
  rules_ = rules;
}

const Phrasebook& Phrasebook::get() {
  static const Phrasebook* book = new Phrasebook();  // never destroyed: shared by threads until exit
  return *book;
}

const std::vector<std::string>& Phrasebook::set(PhraseSet s, Task t) const {
  switch (s) {
    case PhraseSet::kTrain:
      return train(t);
    case PhraseSet::kTest:
      return test(t);
    case PhraseSet::kOodSyn:
      return ood_syn(t);
  }
  throw std::invalid_argument("phrasebook: unknown phrase set");
}

const std::vector<std::string>& Phrasebook::non_task(std::string_view label) const {
  for (int i = 0; i < kNumNonTask; ++i)
    if (kNonTaskLabels[i] == label) return non_task_[i];
  throw std::invalid_argument("phrasebook: unknown non-task label '" + std::string(label) + "'");
}

std::string Phrasebook::sample_train(std::string_view label, std::mt19937_64& rng) const {
  auto it = rules_->label_rule.find(label);
  if (it == rules_->label_rule.end())
    throw std::invalid_argument("phrasebook: unknown label '" + std::string(label) + "'");
  for (int tries = 0; tries < 64; ++tries) {
    std::string s = rules_->g.sample(it->second, rng);
    if (!rules_->held_out.count(s)) return s;
  }
  // practically unreachable (held-out phrasings are ~14% of each task's): a uniform training one.
  for (int t = 0; t < sim::kNumTasks; ++t)
    if (label == kTaskTemplates[t].label) return train_[t][rng() % train_[t].size()];
  const auto& pool = non_task(label);
  return pool[rng() % pool.size()];
}

const std::string& Phrasebook::sample_test(Task t, std::mt19937_64& rng) const {
  const auto& v = test(t);
  return v[rng() % v.size()];
}

bool Phrasebook::grammar_makes(std::string_view text) const {
  std::vector<std::string_view> heads = {text}, cores;
  for (const auto& p : rules_->prefixes)
    if (text.size() > p.size() + 1 && text.substr(0, p.size()) == p && text[p.size()] == ' ')
      heads.push_back(text.substr(p.size() + 1));
  for (std::string_view h : heads) {
    cores.push_back(h);
    for (const auto& s : rules_->suffixes)
      if (h.size() > s.size() + 1 && h.substr(h.size() - s.size()) == s && h[h.size() - s.size() - 1] == ' ')
        cores.push_back(h.substr(0, h.size() - s.size() - 1));
  }
  for (std::string_view c : cores)
    if (rules_->clauses.count(std::string(c))) return true;
  return false;
}

std::string Phrasebook::sample_prefix(std::mt19937_64& rng) const { return rules_->g.sample(rules_->prefix, rng); }
std::string Phrasebook::sample_suffix(std::mt19937_64& rng) const { return rules_->g.sample(rules_->suffix, rng); }
std::string Phrasebook::sample_joiner(std::mt19937_64& rng) const { return rules_->g.sample(rules_->joiner, rng); }

std::string Phrasebook::sample_filler(Filler kind, std::mt19937_64& rng) const {
  const int k = static_cast<int>(kind);
  if (k < 0 || k >= kNumFillers) throw std::invalid_argument("phrasebook: unknown filler kind");
  return rules_->g.sample(rules_->filler[k], rng);
}

const std::vector<std::string>& Phrasebook::fillers(Filler kind) const {
  const int k = static_cast<int>(kind);
  if (k < 0 || k >= kNumFillers) throw std::invalid_argument("phrasebook: unknown filler kind");
  return rules_->filler_list[k];
}

const std::vector<std::string>& train_instructions(Task t) { return Phrasebook::get().train(t); }
const std::vector<std::string>& test_instructions(Task t) { return Phrasebook::get().test(t); }
const std::vector<std::string>& ood_syn_instructions(Task t) { return Phrasebook::get().ood_syn(t); }

std::vector<std::string> synonym_variants(
    std::string_view text, const std::vector<std::pair<std::string, std::vector<std::string>>>& synonyms) {
  const std::vector<std::string> w = split_words(text);
  // spans of matched keys, longest first at each position, non-overlapping, left to right.
  struct Span {
    size_t begin, len;
    const std::vector<std::string>* syns;
  };
  std::vector<Span> spans;
  for (size_t i = 0; i < w.size();) {
    const Span* best = nullptr;
    Span cand{};
    for (auto& [key, syns] : synonyms) {
      auto kw = split_words(key);
      if (kw.empty() || i + kw.size() > w.size() || (best && kw.size() <= best->len)) continue;
      if (std::equal(kw.begin(), kw.end(), w.begin() + i)) {
        cand = Span{i, kw.size(), &syns};
        best = &cand;
      }
    }
    if (best) {
      spans.push_back(*best);
      i += best->len;
    } else {
      ++i;
    }
  }
  std::set<std::string> out;
  // mixed-radix counter over spans: digit 0 keeps the key, digit k uses synonym k-1.
  std::vector<size_t> digit(spans.size(), 0);
  for (;;) {
    size_t j = 0;
    while (j < spans.size() && ++digit[j] > spans[j].syns->size()) digit[j++] = 0;
    if (j == spans.size()) break;  // wrapped around: every combination seen
    std::string s;
    size_t next = 0;
    for (size_t k = 0; k <= spans.size(); ++k) {
      const size_t end = k < spans.size() ? spans[k].begin : w.size();
      for (; next < end; ++next) s += (s.empty() ? "" : " ") + w[next];
      if (k == spans.size()) break;
      if (digit[k] == 0) {
        for (size_t m = 0; m < spans[k].len; ++m) s += (s.empty() ? "" : " ") + w[spans[k].begin + m];
      } else {
        s += (s.empty() ? "" : " ") + (*spans[k].syns)[digit[k] - 1];
      }
      next = spans[k].begin + spans[k].len;
    }
    out.insert(s);
  }
  return {out.begin(), out.end()};
}

}  // namespace mcil::lang
