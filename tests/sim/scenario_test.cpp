#include "sim/scenario.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "sim/base/error.h"

namespace codiff::sim {
namespace {

const std::string kScenarios = std::string(CODIFF_SOURCE_DIR) + "/scenarios";

std::string ErrorOf(const std::string& text) {
  try {
    ParseScenario(text, "s.yaml", kScenarios);
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

TEST(Scenario, ShippedScenariosLoadAndRoundTrip) {
  for (const char* name : {"intersection", "urban_grid", "highway", "dense_jam"}) {
    SCOPED_TRACE(name);
    const Scenario s = LoadScenario(kScenarios + "/" + name + ".yaml");
    EXPECT_EQ(s.name, name);
    // The effective config reads back to the same config.
    const Scenario again = ParseScenario(ToYaml(s), "effective.yaml", s.base_dir);
    EXPECT_EQ(ToYaml(again), ToYaml(s));
  }
}

TEST(Scenario, MinimalScenarioGetsDefaults) {
  const Scenario s = ParseScenario("name: t\nnetwork: {kind: grid}\n", "s.yaml", kScenarios);
  EXPECT_EQ(s.network.grid.x_number, 4);
  EXPECT_EQ(s.agents.connected_vehicles, 3);
  EXPECT_EQ(s.sumo.backend, "libsumo");
  EXPECT_DOUBLE_EQ(s.sumo.step, 0.1);
}

TEST(Scenario, ValidationMessagesNameTheField) {
  const std::string base = "name: t\nnetwork: {kind: grid}\n";
  EXPECT_EQ(ErrorOf("network: {kind: grid}\n"), "s.yaml:1: missing required key 'name'");
  EXPECT_EQ(ErrorOf("name: t\nnetwork: {kind: hexagon}\n"),
            "s.yaml: 'network.kind': expected one of grid | spider | random | plain | file, got "
            "'hexagon'");
  EXPECT_EQ(ErrorOf(base + "demand: {period: 0}\n"),
            "s.yaml: 'demand.period': expected a value > 0, got 0.0 (0, no random trips, is for a "
            "closed-loop scene: drive.typology)");
  EXPECT_EQ(ErrorOf(base + "agents: {connected_vehicles: 2}\nagents: {connected_vehicles: 9}\n"),
            "s.yaml:4: duplicate key 'agents' (first on line 3)");
  EXPECT_EQ(ErrorOf(base + "demand: {warmup: 1e9}\n"),
            "s.yaml: 'demand.warmup': expected 0 to 3600 s (an hour fills any network), got 1e+09");
  EXPECT_EQ(ErrorOf(base + "demand: {mix: {passenger: -1}}\n"),
            "s.yaml: 'demand.mix.passenger': expected a value >= 0, got -1.0");
  EXPECT_EQ(ErrorOf(base + "agents: {classes: [tank]}\n"),
            "s.yaml: 'agents.classes[0]': expected one of car | van | truck | bus | motorcycle | "
            "bicycle, got 'tank'");
  EXPECT_EQ(ErrorOf(base + "sumo: {backend: carla}\n"),
            "s.yaml: 'sumo.backend': expected one of libsumo | traci, got 'carla'");
  EXPECT_EQ(ErrorOf(base + "rsus: [{junction: C, offset: [1]}]\n"),
            "s.yaml: 'rsus[0].offset': expected [east, north] in metres");
  EXPECT_EQ(ErrorOf(base + "rsus: [{offset: [1, 1]}]\n"),
            "s.yaml:3: missing required key 'rsus[0].junction'");
  EXPECT_EQ(ErrorOf("name: t\nnetwork: {kind: file, file: nowhere.net.xml}\n"),
            "s.yaml: 'network.file': expected an existing file, '" + kScenarios +
                "/nowhere.net.xml' is not one");
  EXPECT_EQ(ErrorOf(base + "frames: ten\n"), "s.yaml:3: 'frames': expected an integer, got 'ten'");
  EXPECT_EQ(ErrorOf(base + "agents: {connected_vehicles: 0}\n"),
            "s.yaml: 'agents.connected_vehicles': expected at least one connected vehicle or one "
            "RSU");
}

// Regression (found by tests/fuzz/scenario_fuzz): a network file name longer than the OS allows
// escaped as std::filesystem_error ("File name too long") instead of the field's error.
TEST(Scenario, AFileNameTooLongForTheSystemIsNoFile) {
  const std::string name(5000, 'n');
  EXPECT_EQ(ErrorOf("name: t\nnetwork: {kind: file, file: " + name + "}\n"),
            "s.yaml: 'network.file': expected an existing file, '" + kScenarios + "/" + name +
                "' is not one");
}

TEST(Scenario, MalformedYamlAndMissingFile) {
  EXPECT_EQ(ErrorOf("name: [unclosed\n"),
            "s.yaml:2: malformed YAML: end of sequence flow not found");
  try {
    LoadScenario("/nonexistent/x.yaml");
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "/nonexistent/x.yaml: cannot open scenario file");
  }
}

TEST(Scenario, DeepNestingIsAClearErrorNamingTheFile) {
  // yaml-cpp said "bad file" (after 20 s and 2.5 GB for 10^7 brackets).
  EXPECT_EQ(ErrorOf("name: " + std::string(100000, '[') + "\n"),
            "s.yaml:1: malformed YAML: brackets nested more than 100 deep (a config needs a "
            "handful)");
  std::string block = "name: t\nnetwork:\n";
  for (int i = 1; i <= 600; ++i)
    block += std::string(2 * static_cast<std::size_t>(i), ' ') + "a:\n";
  const std::string error = ErrorOf(block);
  EXPECT_EQ(error.rfind("s.yaml:", 0), 0u) << error;
  EXPECT_NE(error.find(": malformed YAML: nested deeper than the parser allows"), std::string::npos)
      << error;
  // Brackets in quoted strings and comments are text, not nesting.
  const std::string many(150, '[');
  const Scenario s = ParseScenario(
      "name: \"" + many + "\"  # " + many + "\nnetwork: {kind: grid}\n", "s.yaml", kScenarios);
  EXPECT_EQ(s.name, many);
}

// Sizes that would run for hours or exhaust memory before anything could fail are refused up
// front, naming the field (a probe's 1000 x 1000 grid ran netgenerate for an hour).
TEST(Scenario, WhatCannotFinishIsRefusedNamingTheField) {
  EXPECT_EQ(ErrorOf("name: t\nnetwork: {kind: grid, grid: {x_number: 1000, y_number: 1000}}\n"),
            "s.yaml: 'network.grid.x_number': expected 2..100 junctions");
  EXPECT_EQ(ErrorOf("name: t\nnetwork: {kind: random, random: {iterations: 1000000000}}\n"),
            "s.yaml: 'network.random.iterations': expected 1..10000 iterations (one edge each)");
  EXPECT_EQ(ErrorOf("name: t\nnetwork: {kind: grid}\nframes: 100000000\n"),
            "s.yaml: 'frames': expected 1..1000000 ticks");
  EXPECT_EQ(ErrorOf("name: t\nnetwork: {kind: grid}\nchannel: {delay: fixed, delay_ms: 1e12}\n"),
            "s.yaml: 'channel.delay_ms': expected 0..60000 ms, got 1e+12");
}

// Overrides (codiff.World's) read over a loaded scenario: what they name changes, nested
// mappings keep their other keys, the required keys need not be repeated, unknown keys and bad
// values are errors naming the overrides, and the result is validated.
TEST(Scenario, OverridesChangeWhatTheyNameAndKeepTheRest) {
  const Scenario base = LoadScenario(kScenarios + "/intersection.yaml");
  const Scenario s = OverlayScenario(base, "{frames: 7, demand: {period: 0.5}}", "overrides");
  EXPECT_EQ(s.frames, 7);
  EXPECT_EQ(s.demand.period, 0.5);
  EXPECT_EQ(s.name, base.name);
  EXPECT_EQ(s.demand.warmup, base.demand.warmup);
  EXPECT_EQ(s.network.kind, base.network.kind);
  EXPECT_EQ(ToYaml(OverlayScenario(base, "", "overrides")), ToYaml(base));
  const auto error_of = [&base](const std::string& text) {
    try {
      OverlayScenario(base, text, "overrides");
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_EQ(error_of("{demand: {perod: 1}}").rfind("overrides:1: unknown key 'demand.perod'", 0),
            0u);
  EXPECT_NE(error_of("{frames: many}").find("'frames'"), std::string::npos);
  EXPECT_NE(error_of("{demand: {period: 0}}").find("demand.period"), std::string::npos);
}

}  // namespace
}  // namespace codiff::sim
