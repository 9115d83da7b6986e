#include "lang/grammar.h"

#include <algorithm>

namespace mcil::lang {

struct Grammar::Node {
  enum Kind { kSeq, kAlt, kWord, kClass } kind = kSeq;
  std::string text;  // kWord: the word; kClass: the class name
  std::vector<Node> kids;
};

struct Grammar::Impl {
  std::vector<Node> rules;
  std::map<std::string, int> classes;  // name -> rule id

  // recursive-descent parser over one template; `src` is kept for error messages.
  struct Parser {
    std::string_view s, src;
    size_t i = 0;
    [[noreturn]] void fail(const std::string& what) const {
      throw GrammarError("grammar: " + what + " at offset " + std::to_string(i) + " in template \"" + std::string(src) +
                         "\"");
    }
    Node seq() {
      Node n;
      n.kind = Node::kSeq;
      while (i < s.size()) {
        char c = s[i];
        if (c == ' ') {
          ++i;
        } else if (c == ')' || c == '|' || c == ']') {
          break;
        } else if (c == '(') {
          ++i;
          Node alt;
          alt.kind = Node::kAlt;
          for (;;) {
            alt.kids.push_back(seq());
            if (i >= s.size()) fail("unclosed '('");
            if (s[i] == '|') {
              ++i;
              continue;
            }
            if (s[i] != ')') fail("expected ')'");
            ++i;
            break;
          }
          n.kids.push_back(std::move(alt));
        } else if (c == '[') {
          ++i;
          Node alt;
          alt.kind = Node::kAlt;
          for (;;) {
            alt.kids.push_back(seq());
            if (i < s.size() && s[i] == '|') {
              ++i;
              continue;
            }
            if (i >= s.size() || s[i] != ']') fail("expected ']'");
            ++i;
            break;
          }
          alt.kids.push_back(Node{});  // the empty alternative
          n.kids.push_back(std::move(alt));
        } else if (c == '{') {
          size_t e = s.find('}', i);
          if (e == std::string_view::npos) fail("unclosed '{'");
          Node k;
          k.kind = Node::kClass;
          k.text = std::string(s.substr(i + 1, e - i - 1));
          if (k.text.empty()) fail("empty class name");
          i = e + 1;
          n.kids.push_back(std::move(k));
        } else if (c == '}') {
          fail("stray '}'");
        } else {
          size_t b = i;
          while (i < s.size() && std::string_view(" ()|[]{}").find(s[i]) == std::string_view::npos) ++i;
          Node w;
          w.kind = Node::kWord;
          w.text = std::string(s.substr(b, i - b));
          n.kids.push_back(std::move(w));
        }
      }
      return n;
    }
  };

  int parse(std::string_view tmpl) {
    Parser p{tmpl, tmpl};
    Node n = p.seq();
    if (p.i != tmpl.size()) p.fail(std::string("unexpected '") + tmpl[p.i] + "'");
    rules.push_back(std::move(n));
    return static_cast<int>(rules.size()) - 1;
  }

  const Node& klass(const std::string& name) const {
    auto it = classes.find(name);
    if (it == classes.end()) throw GrammarError("grammar: undefined class {" + name + "}");
    return rules[it->second];
  }

  static std::string join(const std::string& a, const std::string& b) {
    if (a.empty()) return b;
    if (b.empty()) return a;
    return a + " " + b;
  }

  std::vector<std::string> expand(const Node& n, size_t limit, int depth) const {
    if (depth > 32) throw GrammarError("grammar: classes nest deeper than 32 (a cycle?)");
    switch (n.kind) {
      case Node::kWord:
        return {n.text};
      case Node::kClass:
        return expand(klass(n.text), limit, depth + 1);
      case Node::kAlt: {
        std::vector<std::string> out;
        for (const Node& k : n.kids) {
          auto e = expand(k, limit, depth);
          out.insert(out.end(), e.begin(), e.end());
          if (out.size() > limit) throw GrammarError("grammar: more than " + std::to_string(limit) + " expansions");
        }
        return out;
      }
      case Node::kSeq: {
        std::vector<std::string> acc{""};
        for (const Node& k : n.kids) {
          auto e = expand(k, limit, depth);
          if (acc.size() * e.size() > limit)
            throw GrammarError("grammar: more than " + std::to_string(limit) + " expansions");
          std::vector<std::string> next;
          next.reserve(acc.size() * e.size());
          for (const auto& a : acc)
            for (const auto& b : e) next.push_back(join(a, b));
          acc.swap(next);
        }
        return acc;
      }
    }
    return {};
  }

  void sample(const Node& n, std::mt19937_64& rng, std::string* out, int depth) const {
    if (depth > 32) throw GrammarError("grammar: classes nest deeper than 32 (a cycle?)");
    switch (n.kind) {
      case Node::kWord:
        if (!out->empty()) out->push_back(' ');
        out->append(n.text);
        return;
      case Node::kClass:
        sample(klass(n.text), rng, out, depth + 1);
        return;
      case Node::kAlt: {
        // uniform over alternatives; the modulo bias of a 64-bit draw is negligible here.
        const Node& k = n.kids[rng() % n.kids.size()];
        sample(k, rng, out, depth);
        return;
      }
      case Node::kSeq:
        for (const Node& k : n.kids) sample(k, rng, out, depth);
        return;
    }
  }

  void words(const Node& n, std::vector<std::string>* out, int depth) const {
    if (depth > 32) throw GrammarError("grammar: classes nest deeper than 32 (a cycle?)");
    if (n.kind == Node::kWord) out->push_back(n.text);
    if (n.kind == Node::kClass) words(klass(n.text), out, depth + 1);
    for (const Node& k : n.kids) words(k, out, depth);
  }
};

Grammar::Grammar() : impl_(std::make_unique<Impl>()) {}
Grammar::~Grammar() = default;
Grammar::Grammar(Grammar&&) noexcept = default;
Grammar& Grammar::operator=(Grammar&&) noexcept = default;

void Grammar::define(const std::string& name, std::string_view tmpl) {
  if (impl_->classes.count(name)) throw GrammarError("grammar: class {" + name + "} defined twice");
  impl_->classes[name] = impl_->parse(tmpl);
}

int Grammar::add_rule(std::string_view tmpl) { return impl_->parse(tmpl); }

std::vector<std::string> Grammar::expand_all(int id, size_t limit) const {
  auto v = impl_->expand(impl_->rules.at(id), limit, 0);
  std::sort(v.begin(), v.end());
  v.erase(std::unique(v.begin(), v.end()), v.end());
  return v;
}

std::string Grammar::sample(int id, std::mt19937_64& rng) const {
  std::string out;
  impl_->sample(impl_->rules.at(id), rng, &out, 0);
  return out;
}

void Grammar::collect_words(int id, std::vector<std::string>* out) const { impl_->words(impl_->rules.at(id), out, 0); }

std::vector<std::string> split_words(std::string_view s) {
  std::vector<std::string> out;
  size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && s[i] == ' ') ++i;
    size_t b = i;
    while (i < s.size() && s[i] != ' ') ++i;
    if (i > b) out.emplace_back(s.substr(b, i - b));
  }
  return out;
}

}  // namespace mcil::lang
