// fpc answer render|parse and fpc prompt: the supervisor's language from the command line.
#include <cstdlib>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "apps/commands.h"
#include "apps/language_options.h"
#include "supervisor/answer.h"
#include "supervisor/correction.h"
#include "supervisor/prompt.h"

namespace fpc::apps {

void add_answer_command(CLI::App& app) {
  CLI::App* answer = app.add_subcommand("answer", "render a delta as answer text, or parse answer text");
  answer->require_subcommand(1);

  struct RenderOptions {
    LanguageOptions language;
    std::vector<double> delta;
  };
  auto render = std::make_shared<RenderOptions>();
  CLI::App* r = answer->add_subcommand("render", "print the answer text for a delta DX DY DZ DRZ");
  r->add_option("delta", render->delta, "DX DY DZ DRZ (metres, radians)")->required()->expected(4);
  render->language.add_to(*r);
  r->callback([render] {
    render->language.resolve();
    const auto& d = render->delta;
    std::cout << render_delta({d[0], d[1], d[2], d[3]}, render->language.language) << "\n";
  });

  struct ParseOptions {
    LanguageOptions language;
    std::string text;
  };
  auto parse = std::make_shared<ParseOptions>();
  CLI::App* p = answer->add_subcommand("parse", "parse answer text; print {approve, delta, clauses} as JSON");
  p->add_option("text", parse->text, "the answer text")->required();
  parse->language.add_to(*p);
  p->callback([parse] {
    parse->language.resolve();
    const LanguageConfig& lang = parse->language.language;
    const ParseResult result = parse_answer(parse->text, lang);
    if (!result.ok) {
      std::cerr << "fpc answer parse: " << result.error << "\n";
      throw ExitStatus{1};
    }
    nlohmann::json clauses = nlohmann::json::array();
    for (const Axis axis : lang.clause_order) {
      const AxisClause& c = result.answer.axes[static_cast<int>(axis)];
      if (c.present()) clauses.push_back(render_clause(axis, c, lang));
    }
    const nlohmann::ordered_json out = {{"approve", result.answer.approve},
                                        {"delta", correction_delta(result.answer, parse->language.correction)},
                                        {"clauses", clauses}};
    std::cout << out.dump() << "\n";
  });
}

void add_prompt_command(CLI::App& app) {
  struct PromptOptions {
    LanguageOptions language;
    PromptConfig prompt;
    std::string instruction;
    std::string event;
    bool no_examples = false;
    bool no_base_frame_note = false;
  };
  auto o = std::make_shared<PromptOptions>();
  CLI::App* cmd = app.add_subcommand("prompt", "print the supervisor prompt for an instruction and gripper event");
  cmd->add_option("--instruction", o->instruction, "the task instruction")->required();
  cmd->add_option("--event", o->event, "close or open")->required()->check(CLI::IsMember({"close", "open"}));
  cmd->add_flag("--no-examples", o->no_examples, "leave out the example samples (the paper's ablation)");
  cmd->add_flag("--no-base-frame-note", o->no_base_frame_note, "leave out the sentence on the base frame");
  o->language.add_to(*cmd);
  cmd->callback([o] {
    o->language.resolve();
    o->prompt.examples = !o->no_examples;
    o->prompt.base_frame_note = !o->no_base_frame_note;
    std::cout << build_prompt(o->instruction, parse_gripper_event(o->event), o->language.language, o->prompt) << "\n";
  });
}

}  // namespace fpc::apps
