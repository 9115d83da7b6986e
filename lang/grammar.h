// a tiny paraphrase grammar: templates with alternatives, optional parts and named classes,
// expanded either exhaustively (to enumerate instruction sets) or at random (the annotator).
//
// template syntax (words separated by spaces):
//   (a b|c|)   one of the alternatives; an alternative may be empty
//   [a b|c]    optional (same as (a b|c|))
//   {name}     a named class, itself a template (e.g. {drawer} -> "(drawer|desk drawer)")
// everything else is a literal word. expansions are word lists joined by single spaces.
#pragma once
#include <cstdint>
#include <map>
#include <memory>
#include <random>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace mcil::lang {

struct GrammarError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class Grammar {
 public:
  Grammar();
  ~Grammar();
  Grammar(Grammar&&) noexcept;
  Grammar& operator=(Grammar&&) noexcept;

  // defines class `name`; throws GrammarError naming the template on a syntax error.
  void define(const std::string& name, std::string_view tmpl);
  // parses a template into a rule id usable with expand_all/sample.
  int add_rule(std::string_view tmpl);

  // every distinct expansion of rule `id`, sorted; throws GrammarError past `limit` results
  // (guards against combinatorial blow-up) or on an undefined class.
  std::vector<std::string> expand_all(int id, size_t limit = 100000) const;
  // one expansion chosen by uniform choices at each alternative (so short, common forms are
  // more likely than in the uniform distribution over expand_all).
  std::string sample(int id, std::mt19937_64& rng) const;
  // every literal word that any expansion of rule `id` may contain.
  void collect_words(int id, std::vector<std::string>* out) const;

 private:
  struct Node;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// splits on single spaces, dropping empty pieces.
std::vector<std::string> split_words(std::string_view s);

}  // namespace mcil::lang
