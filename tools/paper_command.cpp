// codiff paper --out DIR [--quick] [--seeds 21,22,23] [--frames N]
//   mpirun -n K codiff paper --out DIR
// The study of the CoDiff paper (Huang et al., "CoDiff: Conditional Diffusion Model for
// Collaborative 3D Object Detection") regenerated on the testbed, as sweeps (tools/sweep_jobs.h):
// the main table (three scenario families standing in for the paper's datasets, σ 0–0.4 at
// 100 ms, every method and aligner), PCM x TCM, relative-pose error before and after
// calibration, cost per frame and message, AP against delay 0–400 ms (with a plot) and extreme
// noise. Each study's jobs and merge are in DIR/STUDY/ (resumable: finished jobs are not rerun);
// DIR/paper.md, paper.json and delay.png hold the tables.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "pipeline/cooperative/sweep.h"
#include "pipeline/line_plot.h"
#include "sim/error.h"
#include "sim/files.h"
#include "sim/stopwatch.h"
#include "tools/commands.h"
#include "tools/flags.h"
#include "tools/sweep_jobs.h"

namespace codiff::tools {

namespace {

namespace fs = std::filesystem;
using pipeline::CooperativeRow;
using pipeline::SweepGroup;

struct PaperFlags {
  std::string out;
  bool quick = false;
  std::vector<std::int64_t> seeds;
  int frames = -1;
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

std::vector<Study> Studies(const PaperFlags& f) {
  const bool q = f.quick;
  pipeline::SweepConfig base;
  base.seeds = !f.seeds.empty() ? f.seeds
               : q              ? std::vector<std::int64_t>{21, 22}
                                : std::vector<std::int64_t>{21, 22, 23};
  base.frames = f.frames > 0 ? f.frames : q ? 20 : 100;
  base.scan_every = 5;
  base.threads = 1;
  const auto scenarios = [&](int count) {
    std::vector<std::string> paths;
    for (int i = 0; i < count; ++i) {
      paths.push_back(ShippedScenario(std::string(kFamilies[i].scenario) + ".yaml"));
    }
    return paths;
  };
  std::vector<Study> studies;
  Study main{"main", "Main table: AP under pose noise with 100 ms delay", base};
  main.sweep.scenarios = scenarios(q ? 1 : 3);
  main.sweep.noise = q ? std::vector<double>{0.0, 0.4} : std::vector<double>{0.0, 0.2, 0.4};
  main.sweep.delays_ms = {100};
  main.sweep.methods =
      q ? std::vector<std::string>{"none", "late", "late-mc", "attfuse", "codiff", "codiff-base"}
        : std::vector<std::string>{"none",    "late",    "late-mc",    "early",
                                   "fcooper", "attfuse", "coalign",    "v2vnet",
                                   "v2xvit",  "codiff",  "codiff-base"};
  main.sweep.aligners = q ? std::vector<std::string>{"none", "pcm"}
                          : std::vector<std::string>{"none", "pcm", "coalign", "roco"};
  studies.push_back(main);
  Study delay{"delay", "AP against delay at σ 0.2 (the paper's delay figure, DAIR-V2X)", base};
  delay.sweep.scenarios = scenarios(1);
  delay.sweep.noise = {0.2};
  delay.sweep.delays_ms =
      q ? std::vector<double>{0, 200} : std::vector<double>{0, 100, 200, 300, 400};
  delay.sweep.methods =
      q ? std::vector<std::string>{"none", "late", "late-mc", "attfuse", "codiff"}
        : std::vector<std::string>{"none", "late", "late-mc", "attfuse", "v2xvit", "codiff"};
  delay.sweep.aligners = {"pcm"};
  studies.push_back(delay);
  Study extreme{"extreme", "Extreme noise with 400 ms delay", base};
  extreme.sweep.scenarios = q ? scenarios(1)
                              : std::vector<std::string>{ShippedScenario("intersection.yaml"),
                                                         ShippedScenario("urban_grid.yaml")};
  extreme.sweep.noise = q ? std::vector<double>{0.8} : std::vector<double>{0.6, 0.8, 1.0};
  extreme.sweep.delays_ms = {400};
  extreme.sweep.methods = delay.sweep.methods;
  extreme.sweep.aligners = {"pcm"};
  studies.push_back(extreme);
  return studies;
}

std::string Stem(const std::string& path) { return fs::path(path).stem().string(); }

const CooperativeRow* FindRow(const SweepGroup& g, const std::string& method,
                              const std::string& aligner, double noise) {
  for (const CooperativeRow& r : g.report.rows) {
    if (r.method == method && r.aligner == aligner && r.noise == noise) return &r;
  }
  return nullptr;
}

std::string Ap(const CooperativeRow* r) {
  if (r == nullptr) return "–";
  char text[48];
  std::snprintf(text, sizeof(text), "%.3f / %.3f", r->ap50, r->ap70);
  return text;
}

std::string Interval(const pipeline::ApInterval& i) {
  char text[64];
  std::snprintf(text, sizeof(text), "%+.3f [%+.3f, %+.3f]", i.value, i.low, i.high);
  return text;
}

// Each cell's name in the tables: "method" for ego-only, "method + aligner" otherwise.
std::string CellName(const std::string& method, const std::string& aligner) {
  return aligner == "-" ? method + " (ego only)" : method + " + " + aligner;
}

// (a): method x aligner rows, a column per noise level, the drop and the standing at the last.
void MainTable(const SweepGroup& g, const pipeline::SweepConfig& sweep, std::ostream& md,
               nlohmann::ordered_json* json) {
  const bool drop_column = sweep.noise.size() > 1;
  md << "| method | ";
  for (const double n : sweep.noise) md << "σ " << n << " | ";
  if (drop_column) md << "drop σ " << sweep.noise.front() << " → " << sweep.noise.back() << " | ";
  md << "standing at σ " << sweep.noise.back() << " (AP@0.5; AP@0.7) |\n|---|";
  for (std::size_t i = 0; i < sweep.noise.size() + (drop_column ? 2 : 1); ++i) md << "---|";
  md << "\n";
  const double last = sweep.noise.back();
  for (const std::string& method : sweep.methods) {
    for (const std::string& aligner : sweep.aligners) {
      const std::string a = method == "none" ? "-" : aligner;
      if (method == "none" && aligner != sweep.aligners.front()) continue;
      md << "| " << CellName(method, a) << " | ";
      nlohmann::ordered_json cells = nlohmann::ordered_json::array();
      for (const double n : sweep.noise) {
        const CooperativeRow* r = FindRow(g, method, a, n);
        md << Ap(r) << " | ";
        if (r != nullptr) cells.push_back({{"noise", n}, {"ap50", r->ap50}, {"ap70", r->ap70}});
      }
      const CooperativeRow *first = FindRow(g, method, a, sweep.noise.front()),
                           *end = FindRow(g, method, a, last);
      char drop[48] = "–";
      if (first != nullptr && end != nullptr) {
        std::snprintf(drop, sizeof(drop), "%+.3f / %+.3f", end->ap50 - first->ap50,
                      end->ap70 - first->ap70);
      }
      if (drop_column) md << drop << " | ";
      char key[96];
      std::snprintf(key, sizeof(key), "%s/%s @ %g", method.c_str(), a.c_str(), last);
      for (const pipeline::CooperativeStanding& s : g.report.standings) {
        if (s.cell != key) continue;
        md << pipeline::StandingVerdict(s.leads50, s.ap50) << " " << Interval(s.ap50) << "; "
           << pipeline::StandingVerdict(s.leads70, s.ap70) << " " << Interval(s.ap70);
      }
      md << " |\n";
      json->push_back(
          {{"scenario", Stem(g.scenario)}, {"method", method}, {"aligner", a}, {"cells", cells}});
    }
  }
}

// (c): PCM x TCM at the highest noise, each against neither, paired on the same frames.
void Ablation(const SweepGroup& g, double noise, std::ostream& md, nlohmann::ordered_json* json) {
  const pipeline::CooperativeTally::CellKey neither{"codiff-base", "none", noise};
  if (g.tally.cells.count(neither) == 0) return;
  md << "| PCM | TCM | cell | AP@0.5 / AP@0.7 | − neither, AP@0.5 | − neither, AP@0.7 |\n"
        "|---|---|---|---|---|---|\n";
  const std::vector<std::pair<std::string, std::string>> cells{
      {"codiff", "pcm"}, {"codiff", "none"}, {"codiff-base", "pcm"}, {"codiff-base", "none"}};
  for (const auto& [method, aligner] : cells) {
    const pipeline::CooperativeTally::CellKey key{method, aligner, noise};
    if (g.tally.cells.count(key) == 0) continue;
    const auto& frames = g.tally.cells.at(key);
    const auto& base = g.tally.cells.at(neither);
    const pipeline::ApInterval d50 = pipeline::BootstrapAp(frames, 0.5, g.options, &base);
    const pipeline::ApInterval d70 = pipeline::BootstrapAp(frames, 0.7, g.options, &base);
    md << "| " << (aligner == "pcm" ? "✓" : "") << " | " << (method == "codiff" ? "✓" : "") << " | "
       << method << " + " << aligner << " | " << Ap(FindRow(g, method, aligner, noise)) << " | "
       << Interval(d50) << " " << pipeline::DifferenceVerdict(d50) << " | " << Interval(d70) << " "
       << pipeline::DifferenceVerdict(d70) << " |\n";
    json->push_back({{"scenario", Stem(g.scenario)},
                     {"cell", method + "/" + aligner},
                     {"noise", noise},
                     {"ap50_minus_neither", {d50.value, d50.low, d50.high}},
                     {"ap70_minus_neither", {d70.value, d70.low, d70.high}}});
  }
}

// Relative-pose error of the honest senders before and after each aligner (late's rows).
void PoseErrors(const SweepGroup& g, const pipeline::SweepConfig& sweep, std::ostream& md) {
  md << "| aligner | ";
  for (const double n : sweep.noise) md << "σ " << n << " (m, °) | ";
  md << "\n|---|";
  for (std::size_t i = 0; i < sweep.noise.size(); ++i) md << "---|";
  md << "\n";
  for (const std::string& aligner : sweep.aligners) {
    md << "| " << aligner << " | ";
    for (const double n : sweep.noise) {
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
  const std::string aligner = sweep.aligners.size() > 1 ? sweep.aligners[1] : sweep.aligners[0];
  md << "| method (+ " << aligner
     << ") | fusion ms per ego-frame | Mbit per message |\n"
        "|---|---|---|\n";
  for (const std::string& method : sweep.methods) {
    if (method == "none") continue;
    const CooperativeRow* r = FindRow(g, method, aligner, sweep.noise.back());
    if (r == nullptr) continue;
    char text[96];
    std::snprintf(text, sizeof(text), "| %s | %.1f | %.3f |\n", method.c_str(), r->fuse_ms,
                  r->mbit_per_message);
    md << text;
  }
}

void RunPaper(const PaperFlags& flags) {
  const Stopwatch watch;
  const std::vector<Study> studies = Studies(flags);
  // Every sweep checked before any job runs.
  for (const Study& s : studies) {
    pipeline::ReadSweepConfig(pipeline::SweepFingerprint(s.sweep), "paper study " + s.id);
  }
  const MpiSession mpi;
  std::map<std::string, pipeline::SweepResult> results;
  for (const Study& s : studies) {
    results[s.id] = RunSweepJobs(s.sweep, flags.out + "/" + s.id, mpi, "paper " + s.id);
  }
  int incomplete = 0;
  if (mpi.rank() == 0) {
    std::ostringstream md;
    nlohmann::ordered_json json;
    json["quick"] = flags.quick;
    json["seeds"] = studies[0].sweep.seeds;
    json["frames"] = studies[0].sweep.frames;
    json["scan_every"] = studies[0].sweep.scan_every;
    md << "# CoDiff's study on the testbed" << (flags.quick ? " (quick)" : "") << "\n\n"
       << "`codiff paper --out " << flags.out << (flags.quick ? " --quick" : "") << "`: seeds";
    for (const std::int64_t s : studies[0].sweep.seeds) md << " " << s;
    md << ", " << studies[0].sweep.frames << " ticks per episode, every "
       << studies[0].sweep.scan_every
       << "th evaluated; AP@0.5 / AP@0.7 (BEV IoU, VOC all-point, global sorting) pooled over the "
          "seeds' episodes; differences paired on the same frames with episode-bootstrap 95 % "
          "intervals ('tied first' and 'tie' when the interval holds 0). Noise σ: σt (m) = σr "
          "(°), Gaussian per agent and frame.\n\nScenario families standing in for the paper's "
          "datasets:\n";
    for (const Family& f : kFamilies) md << "- `" << f.scenario << "`: " << f.stands_for << "\n";
    const Study& main = studies[0];
    const pipeline::SweepResult& mr = results.at("main");
    nlohmann::ordered_json main_json = nlohmann::ordered_json::array(),
                           ablation_json = nlohmann::ordered_json::array();
    md << "\n## (a) Main table: σ " << main.sweep.noise.front() << "–" << main.sweep.noise.back()
       << " with 100 ms delay\n";
    for (const SweepGroup& g : mr.groups) {
      md << "\n### " << Stem(g.scenario) << "\n\n";
      MainTable(g, main.sweep, md, &main_json);
    }
    md << "\n## (c) PCM × TCM at σ " << main.sweep.noise.back()
       << " with 100 ms delay (codiff and codiff-base share weights; the aligner axis turns PCM "
          "on and off)\n";
    for (const SweepGroup& g : mr.groups) {
      md << "\n### " << Stem(g.scenario) << "\n\n";
      Ablation(g, main.sweep.noise.back(), md, &ablation_json);
    }
    md << "\n## Relative-pose error of the senders, median before → after calibration (what "
          "only a simulator can measure)\n";
    for (const SweepGroup& g : mr.groups) {
      md << "\n### " << Stem(g.scenario) << "\n\n";
      PoseErrors(g, main.sweep, md);
    }
    md << "\n## (i) Cost per ego-frame and message size (this machine)\n";
    if (!mr.groups.empty()) {
      md << "\n" << Stem(mr.groups[0].scenario) << ", σ " << main.sweep.noise.back() << ":\n\n";
      Costs(mr.groups[0], main.sweep, md);
    }
    // (b) AP against delay, a table and a plot.
    const Study& delay = studies[1];
    const pipeline::SweepResult& dr = results.at("delay");
    md << "\n## (b) AP@0.5 / AP@0.7 against delay, σ " << delay.sweep.noise[0] << ", "
       << Stem(delay.sweep.scenarios[0]) << "\n\n| method | ";
    for (const double d : delay.sweep.delays_ms) md << d << " ms | ";
    md << "\n|---|";
    for (std::size_t i = 0; i < delay.sweep.delays_ms.size(); ++i) md << "---|";
    md << "\n";
    std::vector<pipeline::PlotSeries> series;
    nlohmann::ordered_json delay_json = nlohmann::ordered_json::array();
    for (const std::string& method : delay.sweep.methods) {
      const std::string aligner = method == "none" ? "-" : "pcm";
      md << "| " << CellName(method, aligner) << " | ";
      pipeline::PlotSeries line{CellName(method, aligner), {}};
      for (const double d : delay.sweep.delays_ms) {
        const CooperativeRow* r = nullptr;
        for (const SweepGroup& g : dr.groups) {
          if (g.delay_ms == d) r = FindRow(g, method, aligner, delay.sweep.noise[0]);
        }
        md << Ap(r) << " | ";
        line.y.push_back(r != nullptr ? r->ap50 : std::nan(""));
        if (r != nullptr) {
          delay_json.push_back(
              {{"method", method}, {"delay_ms", d}, {"ap50", r->ap50}, {"ap70", r->ap70}});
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
          flags.out + "/delay.png",
          {"AP@0.5 against delay, sigma " + std::to_string(delay.sweep.noise[0]).substr(0, 3) +
               ", " + Stem(delay.sweep.scenarios[0]),
           "delay (ms)", "AP@0.5"},
          delay.sweep.delays_ms, series);
      md << "\n![AP@0.5 against delay](delay.png)\n";
    }
    // (j) Extreme noise.
    const Study& extreme = studies[2];
    const pipeline::SweepResult& er = results.at("extreme");
    md << "\n## (j) Extreme noise with " << extreme.sweep.delays_ms[0] << " ms delay\n";
    nlohmann::ordered_json extreme_json = nlohmann::ordered_json::array();
    for (const SweepGroup& g : er.groups) {
      md << "\n### " << Stem(g.scenario) << "\n\n";
      MainTable(g, extreme.sweep, md, &extreme_json);
    }
    md << "\n## Not in this version\n\n(d) distance / edge similarity, (e) τ2, (f) condition "
          "mode, (g) sampler × steps, (h) compression rate, (k) every method under each "
          "attacker, AP by distance and occlusion. Sampler × steps × t_start and the targets are "
          "measured in docs/tcm.md (`codiff run --tcm-sampler --tcm-steps --tcm-start`).\n";
    int jobs = 0;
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
    std::snprintf(footer, sizeof(footer),
                  "\n%d jobs, %.0f s of job time (this run: %.0f s wall, %d rank%s)\n", jobs,
                  job_seconds, watch.Milliseconds() / 1000.0, mpi.ranks(),
                  mpi.ranks() == 1 ? "" : "s");
    md << footer;
    json["main"] = main_json;
    json["ablation"] = ablation_json;
    json["delay"] = delay_json;
    json["extreme"] = extreme_json;
    json["jobs"] = jobs;
    json["job_seconds"] = job_seconds;
    json["studies"] = {{"main", "main/sweep.json"},
                       {"delay", "delay/sweep.json"},
                       {"extreme", "extreme/sweep.json"}};
    sim::WriteFileAtomically(flags.out + "/paper.md", md.str());
    sim::WriteFileAtomically(flags.out + "/paper.json", json.dump(1) + "\n");
    std::printf("%s", md.str().c_str());
    std::printf("wrote %s/paper.md, paper.json%s\n", flags.out.c_str(),
                plotted ? ", delay.png" : "");
  }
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
      "paper", "CoDiff's study on the testbed: main table, PCM x TCM, delay, extreme noise");
  cmd->add_option("--out", flags->out, "folder for the studies' jobs and paper.md / .json / .png")
      ->required();
  cmd->add_flag("--quick", flags->quick,
                "one family, two seeds, 20 ticks, fewer methods: minutes, for a check");
  cmd->add_option("--seeds", flags->seeds, "episodes (default 21,22,23; --quick 21,22)")
      ->delimiter(',')
      ->check(Seed());
  cmd->add_option("--frames", flags->frames, "ticks per episode (default 100; --quick 20)")
      ->check(IntAtLeast(10));
  cmd->callback([flags] { RunPaper(*flags); });
}

}  // namespace codiff::tools
