// The command line a parsed subcommand stands for (tools/invocation.h): what paper.md echoes.
#include "tools/invocation.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace codiff::tools {
namespace {

TEST(ShellQuoted, QuotesOnlyWhatAShellWouldReadOtherwise) {
  EXPECT_EQ(ShellQuoted("/tmp/out_1,a=b:c@d%e+f.g"), "/tmp/out_1,a=b:c@d%e+f.g");
  EXPECT_EQ(ShellQuoted("my run"), "'my run'");
  EXPECT_EQ(ShellQuoted("it's"), "'it'\\''s'");
  EXPECT_EQ(ShellQuoted(""), "''");
  EXPECT_EQ(ShellQuoted("$HOME`x`*"), "'$HOME`x`*'");
}

// `args` parsed by a command with paper's kinds of options, and its Invocation.
std::string InvocationOf(std::vector<std::string> args) {
  CLI::App app{"test", "codiff"};
  CLI::App* cmd = app.add_subcommand("paper", "");
  std::string out, scenario;
  bool quick = false;
  std::vector<std::int64_t> seeds;
  int frames = -1;
  std::vector<double> range;
  std::vector<std::string> weights;
  cmd->add_option("scenario", scenario, "");
  cmd->add_option("--out", out, "");
  cmd->add_flag("--quick", quick, "");
  cmd->add_option("--seeds", seeds, "")->delimiter(',');
  cmd->add_option("--frames", frames, "");
  cmd->add_option("--range", range, "")->expected(4);
  cmd->add_option("--fusion-weights", weights, "");
  args.insert(args.begin(), "paper");
  std::reverse(args.begin(), args.end());  // CLI11 parses a vector from its back
  app.parse(args);
  return Invocation(*cmd);
}

TEST(Invocation, EchoesEveryOptionGivenAndNoDefault) {
  EXPECT_EQ(InvocationOf({"--out", "x"}), "codiff paper --out x");
  EXPECT_EQ(InvocationOf({"--seeds", "21,22", "--quick", "--frames", "30", "--out", "my run"}),
            "codiff paper --out 'my run' --quick --seeds 21,22 --frames 30");
  EXPECT_EQ(InvocationOf({"--seeds", "21", "--seeds", "22"}), "codiff paper --seeds 21,22");
  EXPECT_EQ(InvocationOf({"s.yaml", "--range", "-48", "-48", "48", "48", "--fusion-weights",
                          "fcooper=a.pt", "--fusion-weights", "codiff=b c.pt"}),
            "codiff paper s.yaml --range -48 -48 48 48 --fusion-weights fcooper=a.pt "
            "--fusion-weights 'codiff=b c.pt'");
}

}  // namespace
}  // namespace codiff::tools
