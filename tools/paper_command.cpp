// codiff paper --out DIR [--quick] [--seeds 21,22,23] [--frames N] [--studies main,tau2,...]
//   mpirun -n K codiff paper --out DIR
// The study of the CoDiff paper (Huang et al., "CoDiff: Conditional Diffusion Model for
// Collaborative 3D Object Detection") regenerated on the testbed, as sweeps (tools/sweep_jobs.h):
// the main table (three scenario families standing in for the paper's datasets, σ 0–0.4 at
// 100 ms, every method and aligner), PCM x TCM, relative-pose error before and after
// calibration, cost per frame and message, AP against delay 0–400 ms (with a plot) and extreme
// noise, and the ablations as sweeps over variants of the same episodes: PCM's similarity terms
// and τ2, codiff's sampler × steps, condition mode and compression rate (TCMs fine-tuned per
// variant, models/ablations/), every method under each attacker; and, beyond the paper, AP
// against a link's bandwidth (sim/channel.h's link model). Each study's jobs and merge
// are in DIR/STUDY/ (resumable: finished jobs are not rerun); DIR/paper.md, paper.json and
// the PNG plots (delay.png, link_SCENARIO.png, ...) hold the tables.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "pipeline/cooperative/methods.h"
#include "pipeline/line_plot.h"
#include "pipeline/run/sweep.h"
#include "sim/attacker.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "sim/base/stopwatch.h"
#include "tools/commands.h"
#include "tools/flags.h"
#include "tools/invocation.h"
#include "tools/sweep_jobs.h"

namespace codiff::tools {

namespace {

namespace fs = std::filesystem;
using pipeline::CooperativeRow;
using pipeline::SweepGroup;

struct PaperFlags {
  std::string out;
  bool quick = false;
  std::vector<std::string> studies;  ///< empty: every study
  std::vector<std::int64_t> seeds;
  int frames = -1;
  std::string invocation;  ///< the command line as given (tools/invocation.h), for paper.md
};

// The scenario families standing in for the paper's three datasets.
struct Family {
  const char* scenario;
  const char* stands_for;
};
const Family kFamilies[] = {
    {"intersection", "DAIR-V2X-like: a signalised junction, one roadside unit, two vehicles"},
    {"urban_rsu", "V2XSet-like: a city grid, two roadside units, three vehicles"},
    {"urban_grid", "OPV2V-like: a city grid, four vehicles (V2V only)"}};

struct Study {
  std::string id, title;
  pipeline::SweepConfig sweep;
};

// The studies, in the order paper.md prints them; each one's sweep is the file
// scenarios/paper/ID.yaml (scenarios/paper/quick/ID.yaml with --quick).
struct StudyName {
  const char* id;
  const char* title;
};
const StudyName kStudies[] = {
    {"main", "Main table: AP under pose noise with 100 ms delay"},
    {"delay", "AP against delay at σ 0.2 (the paper's delay figure, DAIR-V2X)"},
    {"link", "AP against the link's bandwidth"},
    {"extreme", "Extreme noise with 400 ms delay"},
    {"similarity", "PCM's graph similarity terms"},
    {"tau2", "PCM's candidate distance τ2"},
    {"sampler", "codiff's sampler × steps"},
    {"condition", "codiff's condition mode"},
    {"rate", "codiff's compression rate τ"},
    {"attackers", "Every method under each attacker"}};

// The ids --studies takes, kStudies' in its order.
std::vector<std::string> StudyIds() {
  std::vector<std::string> ids;
  for (const StudyName& name : kStudies) ids.emplace_back(name.id);
  return ids;
}

// A path in a shipped study file: scenarios/X and models/X are the shipped files, found as codiff
// finds them wherever it runs from (CODIFF_MODELS_DIR for the weights); others as written.
std::string ShippedPath(const std::string& path) {
  if (path.rfind("scenarios/", 0) == 0) return ShippedScenario(path.substr(10));
  if (path.rfind("models/", 0) == 0) {
    const std::string found = FindShippedWeights(path.substr(7));
    if (found.empty()) {
      throw MakeError(path, ": not among the shipped weights (models/, or CODIFF_MODELS_DIR)");
    }
    return found;
  }
  return path;
}

// The studies whose tables compare variants of the same episodes.
bool ComparesVariants(const std::string& id) {
  return id != "main" && id != "delay" && id != "extreme";
}

// The sweep file of each study --studies names (every one without), with --seeds and --frames
// over every job. The file is checked as it is read (ReadSweepConfig) and, with --seeds or
// --frames over it, once more as a whole (ValidateSweep: repeated seeds, delays longer than the
// run), both before any job runs.
std::vector<Study> Studies(const PaperFlags& f) {
  std::vector<Study> studies;
  for (const StudyName& name : kStudies) {
    if (!f.studies.empty() && std::count(f.studies.begin(), f.studies.end(), name.id) == 0) {
      continue;
    }
    const std::string file =
        ShippedScenario(std::string("paper/") + (f.quick ? "quick/" : "") + name.id + ".yaml");
    Study study{name.id, name.title,
                pipeline::ReadSweepConfig(ReadFileOrThrow(file), file, ShippedPath)};
    if (ComparesVariants(name.id) && study.sweep.variants.empty()) {
      throw MakeError(file, ": field 'variants': the ", name.id,
                      " study's tables compare variants, and the file has none");
    }
    if (!f.seeds.empty()) study.sweep.seeds = f.seeds;
    if (f.frames > 0) {
      study.sweep.base.frames = f.frames;
      for (pipeline::SweepVariant& v : study.sweep.variants) v.spec.frames = f.frames;
    }
    if (!f.seeds.empty() || f.frames > 0) {
      pipeline::ValidateSweep(study.sweep, "paper study " + study.id);
    }
    studies.push_back(std::move(study));
  }
  return studies;
}

std::string Stem(const std::string& path) { return pipeline::ScenarioStem(path); }

// The tables name a cell as its report's rows do: method, aligner ("-": ego-only), σ.
struct Cell {
  std::string method, aligner;
  double noise = 0;
};

// A cell's tally in `g`, or null.
const pipeline::CellTally* CellOf(const SweepGroup& g, const Cell& cell) {
  std::optional<pipeline::calib::AlignerKind> kind;
  if (cell.aligner != "-") {
    kind = config::ParseEnum<pipeline::calib::AlignerKind>(cell.aligner, "aligner");
  }
  return g.tally.Find(cell.method, kind, cell.noise);
}

// The sweep's aligners by name, as the tables print them.
std::vector<std::string> AlignerNames(const pipeline::SweepConfig& sweep) {
  std::vector<std::string> names;
  for (const pipeline::calib::AlignerKind k : sweep.base.cooperative.aligners) {
    names.emplace_back(config::NameOf(k));
  }
  return names;
}

const CooperativeRow* FindRow(const SweepGroup& g, const std::string& method,
                              const std::string& aligner, double noise) {
  for (const CooperativeRow& r : g.report.rows) {
    if (r.method == method && r.aligner == aligner && r.noise == noise) return &r;
  }
  return nullptr;
}

// "AP@0.5 / AP@0.7", or "no ground truth" (both have none, or neither: the same boxes).
std::string ApPair(const std::optional<double>& ap50, const std::optional<double>& ap70) {
  if (!ap50 && !ap70) return pipeline::kNoGroundTruth;
  return pipeline::FormatAp(ap50) + " / " + pipeline::FormatAp(ap70);
}

std::string Ap(const CooperativeRow* r) { return r == nullptr ? "–" : ApPair(r->ap50, r->ap70); }

std::string Interval(const pipeline::ApInterval& i) { return pipeline::FormatDifference(i); }

// A difference with its verdict, or "no ground truth" (FormatDifference says it, the verdict
// would say it again).
std::string DifferenceText(const pipeline::ApInterval& d) {
  return d.value ? Interval(d) + " " + pipeline::DifferenceVerdict(d) : pipeline::kNoGroundTruth;
}

// A difference for paper.json: [value, low, high], or null without ground truth.
nlohmann::ordered_json IntervalArray(const pipeline::ApInterval& d) {
  return d.value ? nlohmann::ordered_json{*d.value, d.low, d.high} : nlohmann::ordered_json();
}

// "d50; d70" with verdicts, or "–" where either is missing.
std::string DifferenceCell(const std::optional<pipeline::ApInterval>& d50,
                           const std::optional<pipeline::ApInterval>& d70) {
  if (!d50 || !d70) return "–";
  return DifferenceText(*d50) + "; " + DifferenceText(*d70);
}

// Each cell's name in the tables: "method" for ego-only, "method + aligner" otherwise.
std::string CellName(const std::string& method, const std::string& aligner) {
  return aligner == "-" ? method + " (ego only)" : method + " + " + aligner;
}

// The AP of `method + aligner` in `g` (null: no such group) at each noise level, as table cells;
// returns the ones found, for paper.json.
nlohmann::ordered_json NoiseCells(const SweepGroup* g, const std::vector<double>& noise_levels,
                                  const std::string& method, const std::string& aligner,
                                  std::ostream& md) {
  nlohmann::ordered_json cells = nlohmann::ordered_json::array();
  for (const double n : noise_levels) {
    const CooperativeRow* r = g != nullptr ? FindRow(*g, method, aligner, n) : nullptr;
    md << Ap(r) << " | ";
    if (r != nullptr) {
      cells.push_back(
          {{"noise", n}, {"ap50", pipeline::ApJson(r->ap50)}, {"ap70", pipeline::ApJson(r->ap70)}});
    }
  }
  return cells;
}

// MainTable's header: a column per noise level, the drop (with more than one level), the
// standing and, with `versus_ego`, the difference to ego-only.
void MainTableHeader(const std::vector<double>& noise, bool versus_ego, std::ostream& md) {
  const bool drop_column = noise.size() > 1;
  md << "| method | ";
  for (const double n : noise) md << "σ " << n << " | ";
  if (drop_column) md << "drop σ " << noise.front() << " → " << noise.back() << " | ";
  md << "standing at σ " << noise.back() << " (AP@0.5; AP@0.7) |";
  if (versus_ego) md << " − ego-only at σ " << noise.back() << " (AP@0.5; AP@0.7) |";
  md << "\n|---|";
  const std::size_t columns = noise.size() + (drop_column ? 2 : 1) + (versus_ego ? 1 : 0);
  for (std::size_t i = 0; i < columns; ++i) md << "---|";
  md << "\n";
}

// The change of `method + aligner`'s AP from the lowest noise level to the highest, or "–".
std::string DropText(const SweepGroup& g, const std::string& method, const std::string& aligner,
                     const std::vector<double>& noise) {
  const CooperativeRow* first = FindRow(g, method, aligner, noise.front());
  const CooperativeRow* end = FindRow(g, method, aligner, noise.back());
  if (first == nullptr || end == nullptr) return "–";
  const auto change = [](const std::optional<double>& from, const std::optional<double>& to) {
    return from && to ? std::optional<double>(*to - *from) : std::nullopt;
  };
  const std::optional<double> d50 = change(first->ap50, end->ap50);
  const std::optional<double> d70 = change(first->ap70, end->ap70);
  if (!d50 && !d70) return pipeline::kNoGroundTruth;
  return pipeline::FormatAp(d50, "%+.3f") + " / " + pipeline::FormatAp(d70, "%+.3f");
}

// Cell `key`'s standing against the other cells, at AP@0.5 and AP@0.7.
void StandingText(const SweepGroup& g, const std::string& key, std::ostream& md) {
  for (const pipeline::CooperativeStanding& s : g.report.standings) {
    if (s.cell != key) continue;
    const auto text = [](bool leads, const pipeline::ApInterval& d) {
      return d.value ? pipeline::StandingVerdict(leads, d) + std::string(" ") + Interval(d)
                     : std::string(pipeline::kNoGroundTruth);
    };
    md << text(s.leads50, s.ap50) << "; " << text(s.leads70, s.ap70);
  }
}

// Cell `key` minus ego-only at noise `last`, in the table and in the row of paper.json.
void VersusEgoCell(const SweepGroup& g, const std::string& key, double last, std::ostream& md,
                   nlohmann::ordered_json* row) {
  char ego_key[64];
  std::snprintf(ego_key, sizeof(ego_key), "none/- @ %g", last);
  const pipeline::CooperativeComparison* ego = nullptr;
  for (const pipeline::CooperativeComparison& c : g.report.comparisons) {
    if (c.cell == key && c.baseline == ego_key) ego = &c;
  }
  // Ego-only itself has no comparison (the runner compares fusion cells): "–".
  md << " "
     << (ego == nullptr ? DifferenceCell(std::nullopt, std::nullopt)
                        : DifferenceCell(ego->ap50, ego->ap70))
     << " |";
  if (ego != nullptr) {
    (*row)["ap50_minus_ego_only"] = IntervalArray(ego->ap50);
    (*row)["ap70_minus_ego_only"] = IntervalArray(ego->ap70);
  }
}

// One row of MainTable, cell `method + a`.
void MainTableRow(const SweepGroup& g, const std::vector<double>& noise, const std::string& method,
                  const std::string& a, bool versus_ego, std::ostream& md,
                  nlohmann::ordered_json* json) {
  const double last = noise.back();
  md << "| " << CellName(method, a) << " | ";
  nlohmann::ordered_json cells = NoiseCells(&g, noise, method, a, md);
  if (noise.size() > 1) md << DropText(g, method, a, noise) << " | ";
  char key[96];
  std::snprintf(key, sizeof(key), "%s/%s @ %g", method.c_str(), a.c_str(), last);
  StandingText(g, key, md);
  md << " |";
  nlohmann::ordered_json row{
      {"scenario", Stem(g.scenario)}, {"method", method}, {"aligner", a}, {"cells", cells}};
  if (versus_ego) VersusEgoCell(g, key, last, md, &row);
  md << "\n";
  json->push_back(row);
}

// (a) and (j): method x aligner rows, a column per noise level, the drop and the standing at
// the last; with `versus_ego`, each cell minus ego-only at the last noise level as well.
void MainTable(const SweepGroup& g, const pipeline::SweepConfig& sweep, std::ostream& md,
               nlohmann::ordered_json* json, bool versus_ego = false) {
  const std::vector<double>& noise = sweep.base.cooperative.noise_levels;
  MainTableHeader(noise, versus_ego, md);
  for (const std::string& method : sweep.base.cooperative.methods) {
    for (const std::string& aligner : AlignerNames(sweep)) {
      const std::string a = pipeline::IsEgoOnly(method) ? "-" : aligner;
      if (pipeline::IsEgoOnly(method) && aligner != AlignerNames(sweep).front()) continue;
      MainTableRow(g, noise, method, a, versus_ego, md, json);
    }
  }
}

// Cell `key`'s AP at `iou` in `g` minus cell `base_key`'s in `base`, paired on the same frames
// (the variants of one sweep share their episodes); nullopt if either lacks its cell.
std::optional<pipeline::ApInterval> PairedDifference(const SweepGroup& g, const Cell& key,
                                                     const SweepGroup& base, const Cell& base_key,
                                                     double iou) {
  const pipeline::CellTally *a = CellOf(g, key), *b = CellOf(base, base_key);
  if (a == nullptr || b == nullptr) return std::nullopt;
  return pipeline::BootstrapAp(a->frames, iou, g.options, &b->frames);
}

// (c): PCM x TCM at the highest noise, each against neither, paired on the same frames; a TCM
// row also against the same aligner without the TCM (codiff-base, the TCM's own contribution).
void Ablation(const SweepGroup& g, double noise, std::ostream& md, nlohmann::ordered_json* json) {
  const Cell neither{"codiff-base", "none", noise};
  if (CellOf(g, neither) == nullptr) return;
  md << "| PCM | TCM | cell | AP@0.5 / AP@0.7 | − neither, AP@0.5 | − neither, AP@0.7 | − same "
        "without TCM, AP@0.5; AP@0.7 |\n"
        "|---|---|---|---|---|---|---|\n";
  // Each cell with whether it runs PCM and the TCM.
  struct AblationCell {
    std::string method, aligner;
    bool pcm, tcm;
  };
  const std::vector<AblationCell> cells{{"codiff", "pcm", true, true},
                                        {"codiff", "none", false, true},
                                        {"codiff-base", "pcm", true, false},
                                        {"codiff-base", "none", false, false}};
  for (const auto& [method, aligner, pcm, tcm] : cells) {
    const Cell key{method, aligner, noise};
    const std::optional<pipeline::ApInterval> d50 = PairedDifference(g, key, g, neither, 0.5);
    if (!d50) continue;
    const pipeline::ApInterval d70 = *PairedDifference(g, key, g, neither, 0.7);
    md << "| " << (pcm ? "✓" : "") << " | " << (tcm ? "✓" : "") << " | " << method << " + "
       << aligner << " | " << Ap(FindRow(g, method, aligner, noise)) << " | "
       << DifferenceText(*d50) << " | " << DifferenceText(d70) << " | ";
    nlohmann::ordered_json row{{"scenario", Stem(g.scenario)},
                               {"cell", method + "/" + aligner},
                               {"noise", noise},
                               {"ap50_minus_neither", IntervalArray(*d50)},
                               {"ap70_minus_neither", IntervalArray(d70)}};
    std::optional<pipeline::ApInterval> t50, t70;
    if (tcm) {
      const Cell without{"codiff-base", aligner, noise};
      t50 = PairedDifference(g, key, g, without, 0.5);
      t70 = PairedDifference(g, key, g, without, 0.7);
    }
    md << DifferenceCell(t50, t70) << " |\n";
    if (t50 && t70) {
      row["ap50_minus_without_tcm"] = IntervalArray(*t50);
      row["ap70_minus_without_tcm"] = IntervalArray(*t70);
    }
    json->push_back(row);
  }
}

// Relative-pose error of the honest senders before and after each aligner (late's rows).
void PoseErrors(const SweepGroup& g, const pipeline::SweepConfig& sweep, std::ostream& md) {
  md << "| aligner | ";
  for (const double n : sweep.base.cooperative.noise_levels) md << "σ " << n << " (m, °) | ";
  md << "\n|---|";
  for (std::size_t i = 0; i < sweep.base.cooperative.noise_levels.size(); ++i) md << "---|";
  md << "\n";
  for (const std::string& aligner : AlignerNames(sweep)) {
    md << "| " << aligner << " | ";
    for (const double n : sweep.base.cooperative.noise_levels) {
      const CooperativeRow* r = FindRow(g, "late", aligner, n);
      char text[96] = "–";
      if (r != nullptr) {
        std::snprintf(text, sizeof(text), "%.3f → %.3f, %.3f → %.3f", r->median_before_m,
                      r->median_after_m, r->median_before_deg, r->median_after_deg);
      }
      md << text << " | ";
    }
    md << "\n";
  }
}

// (i): the ego's fusion work per frame and the message size, per method at the highest noise.
void Costs(const SweepGroup& g, const pipeline::SweepConfig& sweep, std::ostream& md) {
  const std::string aligner =
      AlignerNames(sweep).size() > 1 ? AlignerNames(sweep)[1] : AlignerNames(sweep)[0];
  md << "| method (+ " << aligner
     << ") | fusion ms per ego-frame | Mbit per message |\n"
        "|---|---|---|\n";
  for (const std::string& method : sweep.base.cooperative.methods) {
    if (pipeline::IsEgoOnly(method)) continue;
    const CooperativeRow* r =
        FindRow(g, method, aligner, sweep.base.cooperative.noise_levels.back());
    if (r == nullptr) continue;
    char text[96];
    std::snprintf(text, sizeof(text), "| %s | %.1f | %.3f |\n", method.c_str(), r->fuse_ms,
                  r->mbit_per_message);
    md << text;
  }
}

const SweepGroup* FindGroup(const pipeline::SweepResult& r, const std::string& scenario,
                            const std::string& variant) {
  for (const SweepGroup& g : r.groups) {
    if (g.scenario == scenario && g.variant == variant) return &g;
  }
  return nullptr;
}

// (d), (e), (g): one row per variant of `method + aligner`, a column per noise level, each
// variant against the first one at the highest noise; optionally the calibrated pose error
// (of late's rows) or codiff's fusion time.
struct VariantColumns {
  bool pose_error = false;
  bool fusion_ms = false;
  bool uncalibrated_row = false;  ///< first, the method without calibration (aligner none)
};

// What a variant table shows: `method + aligner` over the sweep's variants, with `extra` columns.
struct VariantTableOf {
  const pipeline::SweepConfig& sweep;
  const std::string& method;
  const std::string& aligner;
  VariantColumns extra;
};

// A variant table's title and header, for `scenario`.
void VariantTableHeader(const VariantTableOf& t, const std::string& scenario, std::ostream& md) {
  const std::vector<double>& noise = t.sweep.base.cooperative.noise_levels;
  md << "\n### " << Stem(scenario) << ": " << CellName(t.method, t.aligner) << "\n\n| variant | ";
  for (const double n : noise) md << "σ " << n << " | ";
  md << "− " << t.sweep.variants.front().name << " at σ " << noise.back() << " (AP@0.5; AP@0.7) | ";
  if (t.extra.pose_error)
    md << "pose error after calibration at σ " << noise.back() << " (m, °) | ";
  if (t.extra.fusion_ms) md << "fusion ms per ego-frame | ";
  md << "\n|---|";
  const std::size_t columns =
      noise.size() + 1 + (t.extra.pose_error ? 1 : 0) + (t.extra.fusion_ms ? 1 : 0);
  for (std::size_t i = 0; i < columns; ++i) md << "---|";
  md << "\n";
}

// A variant row's optional columns: late's calibrated pose error in `g` and `end`'s fusion time.
void VariantExtraCells(const VariantTableOf& t, const SweepGroup* g, const std::string& row_aligner,
                       const CooperativeRow* end, std::ostream& md) {
  const double last = t.sweep.base.cooperative.noise_levels.back();
  if (t.extra.pose_error) {
    const CooperativeRow* late = g != nullptr ? FindRow(*g, "late", row_aligner, last) : nullptr;
    char text[64] = "–";
    if (late != nullptr) {
      std::snprintf(text, sizeof(text), "%.3f, %.3f", late->median_after_m, late->median_after_deg);
    }
    md << text << " | ";
  }
  if (t.extra.fusion_ms) {
    char text[32] = "–";
    if (end != nullptr) std::snprintf(text, sizeof(text), "%.1f", end->fuse_ms);
    md << text << " | ";
  }
}

// One row of a variant table: variant `name` with `row_aligner`, in `g` (null: not run), against
// the first variant with the table's aligner, in `base`; returns the row for paper.json.
nlohmann::ordered_json VariantRow(const VariantTableOf& t, const std::string& scenario,
                                  const SweepGroup* g, const SweepGroup* base,
                                  const std::string& name, const std::string& row_aligner,
                                  std::ostream& md) {
  const double last = t.sweep.base.cooperative.noise_levels.back();
  const bool reference = name == t.sweep.variants.front().name && row_aligner == t.aligner;
  md << "| " << (row_aligner == t.aligner ? name : "no matching (aligner none)") << " | ";
  nlohmann::ordered_json cells =
      NoiseCells(g, t.sweep.base.cooperative.noise_levels, t.method, row_aligner, md);
  std::optional<pipeline::ApInterval> d50, d70;
  if (g != nullptr && base != nullptr && !reference) {
    // Another variant's cell, or the first variant's without calibration.
    const Cell key{t.method, row_aligner, last}, reference_key{t.method, t.aligner, last};
    d50 = PairedDifference(*g, key, *base, reference_key, 0.5);
    d70 = PairedDifference(*g, key, *base, reference_key, 0.7);
  }
  md << (reference ? std::string("(reference)") : DifferenceCell(d50, d70)) << " | ";
  const CooperativeRow* end = g != nullptr ? FindRow(*g, t.method, row_aligner, last) : nullptr;
  VariantExtraCells(t, g, row_aligner, end, md);
  md << "\n";
  nlohmann::ordered_json row{{"scenario", Stem(scenario)},
                             {"variant", name},
                             {"method", t.method},
                             {"aligner", row_aligner},
                             {"cells", cells}};
  if (d50 && d70) {
    row["ap50_minus_first"] = IntervalArray(*d50);
    row["ap70_minus_first"] = IntervalArray(*d70);
  }
  if (end != nullptr) row["fuse_ms"] = end->fuse_ms;
  return row;
}

void VariantTable(const pipeline::SweepResult& r, const pipeline::SweepConfig& sweep,
                  const std::string& method, const std::string& aligner, VariantColumns extra,
                  std::ostream& md, nlohmann::ordered_json* json) {
  const VariantTableOf table{sweep, method, aligner, extra};
  const std::string& first = sweep.variants.front().name;
  for (const std::string& scenario : sweep.scenarios) {
    const SweepGroup* base = FindGroup(r, scenario, first);
    VariantTableHeader(table, scenario, md);
    std::vector<std::pair<std::string, std::string>> rows;  // (variant, aligner)
    if (extra.uncalibrated_row) rows.emplace_back(first, "none");
    for (const pipeline::SweepVariant& v : sweep.variants) rows.emplace_back(v.name, aligner);
    for (const auto& [name, row_aligner] : rows) {
      const SweepGroup* g = FindGroup(r, scenario, name);
      json->push_back(VariantRow(table, scenario, g, base, name, row_aligner, md));
    }
  }
}

// AP@0.5 / AP@0.7 per bucket of the evaluator, per method + `aligner` at `noise`: by the
// ground truth's distance from the ego (`of` = &CooperativeRow::by_distance) or by how many
// points the ego's own sweep put on it (&CooperativeRow::by_occlusion): where cooperation pays.
void BucketTable(const SweepGroup& g, const std::vector<std::string>& methods,
                 const std::string& aligner, double noise,
                 std::vector<pipeline::ApRow> CooperativeRow::*of, std::ostream& md,
                 nlohmann::ordered_json* json) {
  const CooperativeRow* any = nullptr;
  for (const CooperativeRow& r : g.report.rows) {
    if (r.noise == noise) any = &r;
  }
  if (any == nullptr) return;
  std::vector<std::string> buckets;
  std::map<std::string, std::int64_t> truth;
  for (const pipeline::ApRow& b : any->*of) {
    if (b.ground_truth == 0) continue;  // beyond the evaluated range, or no such boxes
    if (truth.count(b.bucket) == 0) buckets.push_back(b.bucket);
    truth[b.bucket] = b.ground_truth;
  }
  if (buckets.empty()) {
    md << "(no ground truth in these buckets)\n";
    return;
  }
  md << "| method | ";
  for (const std::string& b : buckets) {
    const bool points = b.rfind("ego:", 0) == 0;
    md << (points ? b.substr(4) + " ego points" : b + " m") << " (" << truth[b] << " boxes) | ";
  }
  md << "\n|---|";
  for (std::size_t i = 0; i < buckets.size(); ++i) md << "---|";
  md << "\n";
  for (const std::string& method : methods) {
    const std::string a = pipeline::IsEgoOnly(method) ? "-" : aligner;
    const CooperativeRow* r = FindRow(g, method, a, noise);
    if (r == nullptr) continue;
    md << "| " << CellName(method, a) << " | ";
    nlohmann::ordered_json cells = nlohmann::ordered_json::array();
    for (const std::string& b : buckets) {
      std::optional<double> ap50, ap70;
      for (const pipeline::ApRow& row : r->*of) {
        if (row.bucket != b) continue;
        if (std::fabs(row.iou - 0.5) < 1e-9) ap50 = row.ap;
        if (std::fabs(row.iou - 0.7) < 1e-9) ap70 = row.ap;
      }
      md << ApPair(ap50, ap70) << " | ";
      cells.push_back(
          {{"bucket", b}, {"ap50", pipeline::ApJson(ap50)}, {"ap70", pipeline::ApJson(ap70)}});
    }
    md << "\n";
    json->push_back({{"scenario", Stem(g.scenario)},
                     {"variant", g.variant},
                     {"method", method},
                     {"aligner", a},
                     {"noise", noise},
                     {"buckets", cells}});
  }
}

// (k): every method (rows) under each attacker (columns), and its worst change against honest
// (the most negative AP@0.5 difference; a gain when every attacker leaves it better off).
void AttackTable(const pipeline::SweepResult& r, const pipeline::SweepConfig& sweep,
                 std::ostream& md, nlohmann::ordered_json* json) {
  const double noise = sweep.base.cooperative.noise_levels.front();
  const std::string aligner = AlignerNames(sweep).front();
  for (const std::string& scenario : sweep.scenarios) {
    const SweepGroup* honest = FindGroup(r, scenario, sweep.variants.front().name);
    md << "\n### " << Stem(scenario) << ", σ " << noise << ", " << sweep.delays_ms.front()
       << " ms, + " << aligner << " (AP@0.5 / AP@0.7)\n\n| method | ";
    for (const pipeline::SweepVariant& v : sweep.variants) md << v.name << " | ";
    md << "worst AP@0.5 change against " << sweep.variants.front().name << " |\n|---|";
    for (std::size_t i = 0; i <= sweep.variants.size(); ++i) md << "---|";
    md << "\n";
    for (const std::string& method : sweep.base.cooperative.methods) {
      const std::string a = pipeline::IsEgoOnly(method) ? "-" : aligner;
      md << "| " << CellName(method, a) << " | ";
      std::optional<pipeline::ApInterval> worst;
      std::string worst_name;
      nlohmann::ordered_json cells = nlohmann::ordered_json::array();
      for (const pipeline::SweepVariant& v : sweep.variants) {
        const SweepGroup* g = FindGroup(r, scenario, v.name);
        const CooperativeRow* row = g != nullptr ? FindRow(*g, method, a, noise) : nullptr;
        md << Ap(row) << " | ";
        if (row == nullptr) continue;
        nlohmann::ordered_json cell{{"variant", v.name},
                                    {"ap50", pipeline::ApJson(row->ap50)},
                                    {"ap70", pipeline::ApJson(row->ap70)}};
        if (honest != nullptr && g != honest) {
          const Cell key{method, a, noise};
          const auto d = PairedDifference(*g, key, *honest, key, 0.5);
          if (d) {
            cell["ap50_minus_honest"] = IntervalArray(*d);
            // A difference without ground truth is no candidate for the worst.
            if (d->value && (!worst || *d->value < *worst->value)) worst = d, worst_name = v.name;
          }
        }
        cells.push_back(cell);
      }
      md << (worst ? worst_name + " " + DifferenceText(*worst) : std::string("–")) << " |\n";
      json->push_back(
          {{"scenario", Stem(scenario)}, {"method", method}, {"aligner", a}, {"cells", cells}});
    }
  }
}

// Each study's sections of paper.md and its entries of paper.json.
using Sections = void (*)(const Study&, const pipeline::SweepResult&, const std::string& out_dir,
                          std::ostream& md, nlohmann::ordered_json* json);

// The main study's AP by distance and by occlusion from the ego at its highest noise.
void MainBucketSections(const Study& main, const pipeline::SweepResult& mr, std::ostream& md,
                        nlohmann::ordered_json* json) {
  struct BucketSection {
    const char* key;
    std::string title;
    std::vector<pipeline::ApRow> CooperativeRow::*of;
  };
  std::ostringstream noise_text;
  noise_text << main.sweep.base.cooperative.noise_levels.back();
  const std::string at = " at σ " + noise_text.str();
  const BucketSection bucket_sections[] = {
      {"main_by_distance",
       "by distance from the ego" + at + " (+ " + AlignerNames(main.sweep).back() +
           "; ego-only without)",
       &CooperativeRow::by_distance},
      {"main_by_occlusion",
       "by occlusion from the ego" + at +
           ": by the points its own sweep put on the object (0: only its partners see it; "
           "boxes of the other buckets are don't-care, every other detection a false positive)",
       &CooperativeRow::by_occlusion}};
  for (const BucketSection& section : bucket_sections) {
    nlohmann::ordered_json rows = nlohmann::ordered_json::array();
    md << "\n## AP@0.5 / AP@0.7 " << section.title << "\n";
    for (const SweepGroup& g : mr.groups) {
      md << "\n### " << Stem(g.scenario) << "\n\n";
      BucketTable(g, main.sweep.base.cooperative.methods,
                  AlignerNames(main.sweep).size() > 1 ? "pcm" : AlignerNames(main.sweep)[0],
                  main.sweep.base.cooperative.noise_levels.back(), section.of, md, &rows);
    }
    (*json)[section.key] = rows;
  }
}

void MainSections(const Study& main, const pipeline::SweepResult& mr, const std::string&,
                  std::ostream& md, nlohmann::ordered_json* json) {
  nlohmann::ordered_json main_json = nlohmann::ordered_json::array(),
                         ablation_json = nlohmann::ordered_json::array();
  md << "\n## (a) Main table: σ " << main.sweep.base.cooperative.noise_levels.front() << "–"
     << main.sweep.base.cooperative.noise_levels.back() << " with 100 ms delay\n";
  for (const SweepGroup& g : mr.groups) {
    md << "\n### " << Stem(g.scenario) << "\n\n";
    MainTable(g, main.sweep, md, &main_json);
  }
  md << "\n## (c) PCM × TCM at σ " << main.sweep.base.cooperative.noise_levels.back()
     << " with 100 ms delay (codiff and codiff-base share weights; the aligner axis turns PCM "
        "on and off)\n";
  for (const SweepGroup& g : mr.groups) {
    md << "\n### " << Stem(g.scenario) << "\n\n";
    Ablation(g, main.sweep.base.cooperative.noise_levels.back(), md, &ablation_json);
  }
  md << "\n## Relative-pose error of the senders, median before → after calibration (what "
        "only a simulator can measure)\n";
  for (const SweepGroup& g : mr.groups) {
    md << "\n### " << Stem(g.scenario) << "\n\n";
    PoseErrors(g, main.sweep, md);
  }
  MainBucketSections(main, mr, md, json);
  md << "\n## (i) Cost per ego-frame and message size (this machine)\n";
  if (!mr.groups.empty()) {
    md << "\n"
       << Stem(mr.groups[0].scenario) << ", σ " << main.sweep.base.cooperative.noise_levels.back()
       << ":\n\n";
    Costs(mr.groups[0], main.sweep, md);
  }
  (*json)["main"] = main_json;
  (*json)["ablation"] = ablation_json;
}

// (b) AP against delay, a table and a plot.
void DelaySections(const Study& delay, const pipeline::SweepResult& dr, const std::string& out_dir,
                   std::ostream& md, nlohmann::ordered_json* json) {
  md << "\n## (b) AP@0.5 / AP@0.7 against delay, σ " << delay.sweep.base.cooperative.noise_levels[0]
     << ", " << Stem(delay.sweep.scenarios[0]) << "\n\n| method | ";
  for (const double d : delay.sweep.delays_ms) md << d << " ms | ";
  md << "\n|---|";
  for (std::size_t i = 0; i < delay.sweep.delays_ms.size(); ++i) md << "---|";
  md << "\n";
  std::vector<pipeline::PlotSeries> series;
  nlohmann::ordered_json delay_json = nlohmann::ordered_json::array();
  for (const std::string& method : delay.sweep.base.cooperative.methods) {
    const std::string aligner = pipeline::IsEgoOnly(method) ? "-" : "pcm";
    md << "| " << CellName(method, aligner) << " | ";
    pipeline::PlotSeries line{CellName(method, aligner), {}};
    for (const double d : delay.sweep.delays_ms) {
      const CooperativeRow* r = nullptr;
      for (const SweepGroup& g : dr.groups) {
        if (g.delay_ms == d)
          r = FindRow(g, method, aligner, delay.sweep.base.cooperative.noise_levels[0]);
      }
      md << Ap(r) << " | ";
      line.y.push_back(r != nullptr && r->ap50 ? *r->ap50 : std::nan(""));  // nan: no point
      if (r != nullptr) {
        delay_json.push_back({{"method", method},
                              {"delay_ms", d},
                              {"ap50", pipeline::ApJson(r->ap50)},
                              {"ap70", pipeline::ApJson(r->ap70)}});
      }
    }
    md << "\n";
    series.push_back(line);
  }
  bool plotted = false;
  for (const pipeline::PlotSeries& s : series) {
    for (const double y : s.y) plotted |= std::isfinite(y);
  }
  if (plotted) {
    pipeline::WriteLinePlotPng(
        out_dir + "/delay.png",
        {"AP@0.5 against delay, sigma " +
             std::to_string(delay.sweep.base.cooperative.noise_levels[0]).substr(0, 3) + ", " +
             Stem(delay.sweep.scenarios[0]),
         "delay (ms)", "AP@0.5"},
        delay.sweep.delays_ms, series);
    md << "\n![AP@0.5 against delay](delay.png)\n";
  }
  (*json)["delay"] = delay_json;
}

// The aligner the link study's tables use for `method`: the sweep's first ("-": ego-only).
std::string LinkAligner(const pipeline::SweepConfig& sweep, const std::string& method) {
  return pipeline::IsEgoOnly(method) ? "-" : AlignerNames(sweep)[0];
}

// A link table's cells of `method + aligner`, one per bandwidth: AP and, for a fusion method, the
// fused messages' mean age and count per frame.
nlohmann::ordered_json LinkCells(const pipeline::SweepResult& r, const pipeline::SweepConfig& sweep,
                                 const std::string& scenario, const std::string& method,
                                 const std::string& aligner, std::ostream& md) {
  const double noise = sweep.base.cooperative.noise_levels[0];
  nlohmann::ordered_json cells = nlohmann::ordered_json::array();
  for (const pipeline::SweepVariant& v : sweep.variants) {
    const SweepGroup* g = FindGroup(r, scenario, v.name);
    const CooperativeRow* row = g ? FindRow(*g, method, aligner, noise) : nullptr;
    md << Ap(row);
    if (row != nullptr && !pipeline::IsEgoOnly(method)) {
      char age[48];
      std::snprintf(age, sizeof(age), " (%.0f ms, %.2f)", row->age_ms, row->messages_per_frame);
      md << age;
    }
    md << " | ";
    if (row != nullptr) {
      cells.push_back({{"variant", v.name},
                       {"link_mbps", v.spec.link_mbps.value_or(-1)},
                       {"ap50", pipeline::ApJson(row->ap50)},
                       {"ap70", pipeline::ApJson(row->ap70)},
                       {"age_ms", row->age_ms},
                       {"messages_per_frame", row->messages_per_frame},
                       {"mbit_per_message", row->mbit_per_message}});
    }
  }
  return cells;
}

// A link table's row of `method`: its message size, its cells and the narrowest link against the
// unlimited one (`base`, the first variant's group); returns the row for paper.json.
nlohmann::ordered_json LinkRow(const pipeline::SweepResult& r, const pipeline::SweepConfig& sweep,
                               const std::string& scenario, const SweepGroup* base,
                               const std::string& method, std::ostream& md) {
  const double noise = sweep.base.cooperative.noise_levels[0];
  const std::string aligner = LinkAligner(sweep, method);
  const CooperativeRow* reference = base ? FindRow(*base, method, aligner, noise) : nullptr;
  char size[32] = "–";
  if (reference != nullptr && !pipeline::IsEgoOnly(method)) {
    std::snprintf(size, sizeof(size), "%.3f", reference->mbit_per_message);
  }
  md << "| " << CellName(method, aligner) << " | " << size << " | ";
  nlohmann::ordered_json cells = LinkCells(r, sweep, scenario, method, aligner, md);
  const SweepGroup* narrow = FindGroup(r, scenario, sweep.variants.back().name);
  std::optional<pipeline::ApInterval> d50, d70;
  if (base != nullptr && narrow != nullptr) {
    const Cell key{method, aligner, noise};
    d50 = PairedDifference(*narrow, key, *base, key, 0.5);
    d70 = PairedDifference(*narrow, key, *base, key, 0.7);
  }
  md << DifferenceCell(d50, d70) << " |\n";
  return {{"scenario", Stem(scenario)},
          {"method", method},
          {"aligner", aligner},
          {"noise", noise},
          {"cells", cells}};
}

// Per scenario, AP@0.5 against log10 of the bandwidth, the unlimited link drawn at 10 Gbit/s.
void LinkPlots(const pipeline::SweepResult& r, const pipeline::SweepConfig& sweep,
               const std::string& out_dir, std::ostream& md) {
  const double noise = sweep.base.cooperative.noise_levels[0];
  std::vector<std::pair<double, std::string>> xs;  // (x, variant), ascending
  for (const pipeline::SweepVariant& v : sweep.variants) {
    xs.emplace_back(std::log10(v.spec.link_mbps.value_or(0) > 0 ? *v.spec.link_mbps : 1e4), v.name);
  }
  std::sort(xs.begin(), xs.end());
  std::vector<double> x;
  for (const auto& [at, name] : xs) x.push_back(at);
  for (const std::string& scenario : sweep.scenarios) {
    std::vector<pipeline::PlotSeries> series;
    bool plotted = false;
    for (const std::string& method : sweep.base.cooperative.methods) {
      const std::string aligner = LinkAligner(sweep, method);
      pipeline::PlotSeries line{CellName(method, aligner), {}};
      for (const auto& [at, name] : xs) {
        const SweepGroup* g = FindGroup(r, scenario, name);
        const CooperativeRow* row = g ? FindRow(*g, method, aligner, noise) : nullptr;
        line.y.push_back(row != nullptr && row->ap50 ? *row->ap50 : std::nan(""));
        plotted |= row != nullptr && row->ap50;
      }
      series.push_back(line);
    }
    if (!plotted || x.size() < 2) continue;
    const std::string png = "link_" + Stem(scenario) + ".png";
    pipeline::WriteLinePlotPng(out_dir + "/" + png,
                               {"AP@0.5 against the link's bandwidth, " + Stem(scenario),
                                "log10 Mbit/s per link (4: unlimited)", "AP@0.5"},
                               x, series);
    md << "\n![AP@0.5 against the link's bandwidth, " << Stem(scenario) << "](" << png << ")\n";
  }
}

// The link study: a row per method, a column per bandwidth (AP and the fused messages' mean age
// on arrival), and the narrowest link against the unlimited one, paired on the same frames.
void LinkSections(const Study& study, const pipeline::SweepResult& r, const std::string& out_dir,
                  std::ostream& md, nlohmann::ordered_json* json) {
  const pipeline::SweepConfig& sweep = study.sweep;
  const std::string& first = sweep.variants.front().name;
  const std::string& last = sweep.variants.back().name;
  nlohmann::ordered_json rows = nlohmann::ordered_json::array();
  md << "\n## AP@0.5 / AP@0.7 against the link's bandwidth (not in the paper): σ "
     << sweep.base.cooperative.noise_levels[0] << ", " << sweep.delays_ms[0]
     << " ms delay, then each message's size over the bandwidth on the air, one message at a "
        "time per link; (ms, n): the fused messages' mean age on arrival and how many the ego "
        "fused per frame\n";
  for (const std::string& scenario : sweep.scenarios) {
    const SweepGroup* base = FindGroup(r, scenario, first);
    md << "\n### " << Stem(scenario) << "\n\n| method | Mbit per message | ";
    for (const pipeline::SweepVariant& v : sweep.variants) md << v.name << " | ";
    md << last << " − " << first << " (AP@0.5; AP@0.7) |\n|---|---|";
    for (std::size_t i = 0; i <= sweep.variants.size(); ++i) md << "---|";
    md << "\n";
    for (const std::string& method : sweep.base.cooperative.methods) {
      rows.push_back(LinkRow(r, sweep, scenario, base, method, md));
    }
  }
  (*json)["link"] = rows;
  LinkPlots(r, sweep, out_dir, md);
}

// (j) Extreme noise.
void ExtremeSections(const Study& extreme, const pipeline::SweepResult& er, const std::string&,
                     std::ostream& md, nlohmann::ordered_json* json) {
  md << "\n## (j) Extreme noise with " << extreme.sweep.delays_ms[0] << " ms delay\n";
  nlohmann::ordered_json extreme_json = nlohmann::ordered_json::array();
  for (const SweepGroup& g : er.groups) {
    md << "\n### " << Stem(g.scenario) << "\n\n";
    MainTable(g, extreme.sweep, md, &extreme_json, /*versus_ego=*/true);
  }
  (*json)["extreme"] = extreme_json;
}

// (d) PCM's similarity terms.
void SimilaritySections(const Study& study, const pipeline::SweepResult& r, const std::string&,
                        std::ostream& md, nlohmann::ordered_json* json) {
  nlohmann::ordered_json rows = nlohmann::ordered_json::array();
  md << "\n## (d) PCM's graph similarity: S = S_edge + S_dis (both), one term, or neither "
        "(nearest: Eq. 3's nearest box is the match), "
     << study.sweep.delays_ms[0] << " ms delay\n";
  VariantTable(r, study.sweep, "late", "pcm", {true, false, true}, md, &rows);
  VariantTable(r, study.sweep, "codiff", "pcm", {false, false, true}, md, &rows);
  (*json)["similarity"] = rows;
}

// (e) PCM's τ2.
void Tau2Sections(const Study& study, const pipeline::SweepResult& r, const std::string&,
                  std::ostream& md, nlohmann::ordered_json* json) {
  nlohmann::ordered_json rows = nlohmann::ordered_json::array();
  md << "\n## (e) PCM's candidate distance τ2 (m), " << study.sweep.delays_ms[0] << " ms delay\n";
  VariantTable(r, study.sweep, "codiff", "pcm", {}, md, &rows);
  (*json)["tau2"] = rows;
}

// (g) codiff's sampler × steps.
void SamplerSections(const Study& study, const pipeline::SweepResult& r, const std::string&,
                     std::ostream& md, nlohmann::ordered_json* json) {
  nlohmann::ordered_json rows = nlohmann::ordered_json::array();
  md << "\n## (g) codiff's sampler × steps k from the weights' t_start, σ "
     << study.sweep.base.cooperative.noise_levels[0] << ", " << study.sweep.delays_ms[0]
     << " ms (codiff-base: the same weights without sampling)\n";
  VariantTable(r, study.sweep, "codiff", "pcm", {false, true}, md, &rows);
  VariantTable(r, study.sweep, "codiff-base", "pcm", {false, true}, md, &rows);
  (*json)["sampler"] = rows;
}

// (f) and (h): each variant a TCM of its own; codiff's and codiff-base's rows per variant.
void TcmVariantSections(const Study& study, const pipeline::SweepResult& r,
                        const std::string& title, const std::string& key, std::ostream& md,
                        nlohmann::ordered_json* json) {
  nlohmann::ordered_json rows = nlohmann::ordered_json::array();
  md << "\n## " << title << "; σ " << study.sweep.base.cooperative.noise_levels[0] << ", "
     << study.sweep.delays_ms[0] << " ms (codiff-base: the variant's heads without sampling)\n";
  VariantTable(r, study.sweep, "codiff", "pcm", {false, true}, md, &rows);
  VariantTable(r, study.sweep, "codiff-base", "pcm", {}, md, &rows);
  (*json)[key] = rows;
}

void ConditionSections(const Study& study, const pipeline::SweepResult& r, const std::string&,
                       std::ostream& md, nlohmann::ordered_json* json) {
  TcmVariantSections(study, r,
                     "(f) codiff's condition: the agents' latents concatenated on the denoiser's "
                     "input (concat, the paper's), their mask-weighted mean added to z_t (add), "
                     "or none; each a TCM fine-tuned with the same steps",
                     "condition", md, json);
}

void RateSections(const Study& study, const pipeline::SweepResult& r, const std::string&,
                  std::ostream& md, nlohmann::ordered_json* json) {
  TcmVariantSections(study, r,
                     "(h) codiff's compression rate τ (latent channels = 192 / τ); each a TCM "
                     "whose codec was trained anew for its τ, then the same steps",
                     "rate", md, json);
}

// (k) Every method under each attacker.
void AttackerSections(const Study& study, const pipeline::SweepResult& r, const std::string&,
                      std::ostream& md, nlohmann::ordered_json* json) {
  nlohmann::ordered_json rows = nlohmann::ordered_json::array();
  md << "\n## (k) Every method under each attacker (agent 1 faulty or hostile, the others "
        "honest; the free-space defence on)\n";
  AttackTable(r, study.sweep, md, &rows);
  (*json)["attackers"] = rows;
  nlohmann::ordered_json distance = nlohmann::ordered_json::array();
  const std::string& honest = study.sweep.variants.front().name;
  for (const std::string& scenario : study.sweep.scenarios) {
    const SweepGroup* g = FindGroup(r, scenario, honest);
    if (g == nullptr) continue;
    md << "\n### AP@0.5 / AP@0.7 by distance from the ego, " << Stem(scenario) << ", " << honest
       << ", σ " << study.sweep.base.cooperative.noise_levels.front() << "\n\n";
    BucketTable(*g, study.sweep.base.cooperative.methods, AlignerNames(study.sweep).front(),
                study.sweep.base.cooperative.noise_levels.front(), &CooperativeRow::by_distance, md,
                &distance);
  }
  (*json)["attackers_by_distance"] = distance;
}

Sections SectionsOf(const std::string& id) {
  const std::map<std::string, Sections> writers{
      {"main", MainSections},           {"delay", DelaySections},
      {"extreme", ExtremeSections},     {"similarity", SimilaritySections},
      {"tau2", Tau2Sections},           {"sampler", SamplerSections},
      {"condition", ConditionSections}, {"rate", RateSections},
      {"attackers", AttackerSections},  {"link", LinkSections}};
  return writers.at(id);
}

// paper.md's title and the command, seeds, episodes and families it was made with; the same
// settings in paper.json.
void PaperHeader(const PaperFlags& flags, const pipeline::SweepConfig& first, std::ostream& md,
                 nlohmann::ordered_json* json) {
  (*json)["quick"] = flags.quick;
  (*json)["seeds"] = first.seeds;
  (*json)["frames"] = first.base.frames.value_or(0);
  (*json)["scan_every"] = first.base.scan_every;
  // Every flag given, so that the line remakes this paper; a backtick in it (quoted for the
  // shell) would end a one-backtick code span.
  const bool backtick = flags.invocation.find('`') != std::string::npos;
  md << "# CoDiff's study on the testbed" << (flags.quick ? " (quick)" : "") << "\n\n"
     << (backtick ? "`` " : "`") << flags.invocation << (backtick ? " ``" : "`") << ": seeds";
  for (const std::int64_t s : first.seeds) md << " " << s;
  md << ", " << first.base.frames.value_or(0) << " ticks per episode, every "
     << first.base.scan_every
     << "th evaluated; AP@0.5 / AP@0.7 (BEV IoU, VOC all-point, global sorting) pooled over the "
        "seeds' episodes; differences paired on the same frames with episode-bootstrap 95 % "
        "intervals ('tied first' and 'tie' when the interval holds 0). Noise σ: σt (m) = σr "
        "(°), Gaussian per agent and frame.\n\nScenario families standing in for the paper's "
        "datasets:\n";
  for (const Family& f : kFamilies) md << "- `" << f.scenario << "`: " << f.stands_for << "\n";
}

// The failed jobs and the time the jobs took, in paper.md and paper.json; returns how many jobs
// have no result.
int PaperFooter(const std::vector<Study>& studies,
                const std::map<std::string, pipeline::SweepResult>& results, const Stopwatch& watch,
                const MpiSession& mpi, std::ostream& md, nlohmann::ordered_json* json) {
  int jobs = 0, incomplete = 0;
  double job_seconds = 0;
  for (const Study& s : studies) {
    const pipeline::SweepResult& r = results.at(s.id);
    jobs += static_cast<int>(pipeline::ExpandJobs(s.sweep).size());
    job_seconds += r.job_seconds;
    incomplete += static_cast<int>(r.failed.size() + r.missing.size());
    for (const auto& [job, error] : r.failed) {
      md << "\n- job " << s.id << "/" << job.name << " failed: " << error;
    }
  }
  char footer[160];
  std::snprintf(
      footer, sizeof(footer), "\n%d jobs, %.0f s of job time (this run: %.0f s wall, %d rank%s)\n",
      jobs, job_seconds, watch.Milliseconds() / 1000.0, mpi.ranks(), mpi.ranks() == 1 ? "" : "s");
  md << footer;
  (*json)["jobs"] = jobs;
  (*json)["job_seconds"] = job_seconds;
  (*json)["studies"] = nlohmann::ordered_json::object();
  for (const Study& s : studies) (*json)["studies"][s.id] = s.id + "/sweep.json";
  return incomplete;
}

// Writes and prints paper.md and paper.json; returns how many jobs have no result.
int WritePaper(const PaperFlags& flags, const std::vector<Study>& studies,
               const std::map<std::string, pipeline::SweepResult>& results, const Stopwatch& watch,
               const MpiSession& mpi) {
  std::ostringstream md;
  nlohmann::ordered_json json;
  PaperHeader(flags, studies.front().sweep, md, &json);
  for (const Study& s : studies) SectionsOf(s.id)(s, results.at(s.id), flags.out, md, &json);
  md << "\nSampler × steps × t_start for earlier weights, and the recipes of the ablations' "
        "TCMs, are in docs/tcm.md.\n";
  const int incomplete = PaperFooter(studies, results, watch, mpi, md, &json);
  WriteFileAtomically(flags.out + "/paper.md", md.str());
  WriteFileAtomically(flags.out + "/paper.json", json.dump(1) + "\n");
  std::printf("%s", md.str().c_str());
  std::printf("wrote %s/paper.md, paper.json%s\n", flags.out.c_str(),
              fs::exists(flags.out + "/delay.png") ? ", delay.png" : "");
  return incomplete;
}

void RunPaper(const PaperFlags& flags) {
  const Stopwatch watch;
  const std::vector<Study> studies = Studies(flags);
  const MpiSession mpi;
  std::map<std::string, pipeline::SweepResult> results;
  for (const Study& s : studies) {
    results[s.id] = RunSweepJobs(s.sweep, flags.out + "/" + s.id, mpi, "paper " + s.id);
  }
  int incomplete = 0;
  if (mpi.rank() == 0) incomplete = WritePaper(flags, studies, results, watch, mpi);
  incomplete = mpi.Broadcast(incomplete);
  if (incomplete > 0 && mpi.rank() == 0) {
    throw MakeError("paper: ", incomplete, " jobs have no result (listed in ", flags.out,
                    "/paper.md); run it again to retry them");
  }
  if (incomplete > 0) std::exit(1);
}

}  // namespace

void AddPaperCommand(CLI::App* app) {
  auto flags = std::make_shared<PaperFlags>();
  CLI::App* cmd = app->add_subcommand(
      "paper",
      "CoDiff's study on the testbed: main table, PCM x TCM, delay, extreme noise, PCM's "
      "similarity and tau2, sampler x steps, condition mode, compression rate, every method "
      "under each attacker");
  cmd->add_option("--out", flags->out, "folder for the studies' jobs and paper.md / .json / .png")
      ->required();
  cmd->add_flag("--quick", flags->quick,
                "one family, two seeds, 20 ticks, fewer methods: minutes, for a check");
  cmd->add_option("--seeds", flags->seeds, "episodes (default 21,22,23; --quick 21,22)")
      ->delimiter(',')
      ->check(Seed());
  cmd->add_option("--frames", flags->frames, "ticks per episode (default 100; --quick 20)")
      ->check(IntAtLeast(10));
  cmd->add_option("--studies", flags->studies,
                  "only these, comma-separated: main (a, c, pose error, i), delay (b), extreme "
                  "(j), similarity (d), tau2 (e), condition (f), sampler (g), rate (h), "
                  "attackers (k), link (AP against bandwidth); default all")
      ->delimiter(',')
      ->check(OneOf(StudyIds()));
  cmd->callback([flags, cmd] {
    flags->invocation = Invocation(*cmd);
    RunPaper(*flags);
  });
}

}  // namespace codiff::tools
