#include "pipeline/drive/drive_study.h"

#include <algorithm>
#include <memory>
#include <set>

#include "pipeline/drive/episode.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"
#include "sim/base/progress.h"

namespace codiff::pipeline::drive {

namespace {

std::vector<PerceptionSource> SourcesOf(const DriveStudySpec& spec, const SpecSource& where) {
  std::vector<PerceptionSource> sources;
  std::set<std::string> named;
  for (const std::string& text : spec.sources) {
    sources.push_back(ParseSource(text, where("sources")));
    if (!named.insert(sources.back().Name()).second) {
      throw MakeError(where("sources"), ": '", text, "' is listed twice");
    }
  }
  if (sources.empty()) throw MakeError(where("sources"), ": expected at least one source");
  return sources;
}

// The cooperative run the method sources share: their methods and aligners, one noise level.
std::optional<RunSpec> MethodRun(const DriveStudySpec& spec,
                                 const std::vector<PerceptionSource>& sources,
                                 const SpecSource& where) {
  RunSpec run = spec.run;
  run.scenario = spec.scenario;
  run.seeds.clear();
  run.cooperative.methods.clear();
  run.cooperative.aligners.clear();
  for (const PerceptionSource& s : sources) {
    AddRunNeeds(s, &run.cooperative.methods, &run.cooperative.aligners);
  }
  if (run.cooperative.noise_levels.size() != 1) {
    throw MakeError(where("noise"), ": one level per drive study, got ",
                    run.cooperative.noise_levels.size());
  }
  if (run.cooperative.methods.empty()) return std::nullopt;
  return run;
}

// The method sources' runs, one per controlled vehicle (the ego's first), each with that
// vehicle's agent as its receiving ego; none for oracle sources only.
std::vector<std::unique_ptr<LoadedRun>> MethodRuns(const DriveStudySpec& spec,
                                                   const std::vector<PerceptionSource>& sources,
                                                   const RunOptions& options,
                                                   const sim::Scenario& scenario) {
  std::vector<std::unique_ptr<LoadedRun>> runs;
  std::optional<RunSpec> run = MethodRun(spec, sources, options.where);
  if (!run) return runs;
  const std::vector<std::string>& slots = scenario.agents.ids;
  for (const std::string& id : sim::ControlledVehicles(scenario.drive)) {
    run->cooperative.ego =
        static_cast<int>(std::find(slots.begin(), slots.end(), id) - slots.begin());
    runs.push_back(std::make_unique<LoadedRun>(*run, options, &scenario));
    runs.back()->runner().HoldTicks();
  }
  return runs;
}

std::string VideoPath(const DriveStudySpec& spec, const PerceptionSource& source,
                      std::int64_t seed) {
  if (spec.video.empty()) return "";
  std::string name = source.Name();
  std::replace(name.begin(), name.end(), '/', '_');
  return spec.video + "/" + name + "_" + std::to_string(seed) + ".avi";
}

// Every seed's episode of every source, and a method's open-loop one after it when asked.
std::vector<EpisodeResult> RunAll(const DriveStudySpec& spec, const sim::Scenario& driven,
                                  const std::vector<std::int64_t>& seeds,
                                  const std::vector<PerceptionSource>& sources,
                                  const std::vector<LoadedRun*>& runs) {
  std::vector<EpisodeResult> episodes;
  std::int64_t total = 0;
  for (const PerceptionSource& source : sources) {
    const bool method = source.kind == PerceptionSource::Kind::kMethod;
    total += static_cast<std::int64_t>(seeds.size()) * (method && spec.open_loop ? 2 : 1);
  }
  std::optional<ProgressBar> progress;
  if (spec.progress_bars) progress.emplace("drive", total);
  const std::vector<LoadedRun*> no_runs;
  for (const std::int64_t seed : seeds) {
    for (const PerceptionSource& source : sources) {
      const bool method = source.kind == PerceptionSource::Kind::kMethod;
      for (const bool open_loop : {false, true}) {
        if (open_loop && !(method && spec.open_loop)) continue;
        DriveOptions drive;
        drive.open_loop = open_loop;
        if (!open_loop) drive.video = VideoPath(spec, source, seed);
        episodes.push_back(RunEpisode(driven, seed, source, method ? runs : no_runs, drive));
        if (progress) progress->Update(static_cast<std::int64_t>(episodes.size()));
      }
    }
  }
  if (progress) progress->Finish();
  return episodes;
}

}  // namespace

DriveReport RunDriveStudy(const DriveStudySpec& spec, RunOptions options) {
  CheckSeeds(spec.seeds, options.where("seeds"));
  const std::vector<PerceptionSource> sources = SourcesOf(spec, options.where);
  sim::Scenario scenario = sim::LoadScenario(spec.scenario);
  if (!scenario.drive.enabled()) {
    throw MakeError(spec.scenario,
                    ": 'drive.typology': not set (a drive study runs a "
                    "closed-loop scene, e.g. scenarios/drive/crossing.yaml)");
  }
  if (spec.frames) scenario.frames = *spec.frames;
  sim::Validate(scenario);
  const std::vector<std::unique_ptr<LoadedRun>> runs = MethodRuns(spec, sources, options, scenario);
  LoadedRun* run = runs.empty() ? nullptr : runs.front().get();
  const std::string weights = run ? run->Outcome("").description : "oracle sources only";
  const sim::Scenario& driven = run ? run->scenario() : scenario;
  const std::vector<std::int64_t> seeds =
      spec.seeds.empty() ? std::vector<std::int64_t>{scenario.random_seed} : spec.seeds;
  std::vector<LoadedRun*> receivers;
  for (const auto& r : runs) receivers.push_back(r.get());
  std::vector<EpisodeResult> episodes = RunAll(spec, driven, seeds, sources, receivers);
  std::string seed_list;
  for (const std::int64_t s : seeds) {
    seed_list += (seed_list.empty() ? "" : ",") + std::to_string(s);
  }
  const std::string noise = config::FormatDouble(spec.run.cooperative.noise_levels.front());
  DriveReport report =
      MakeDriveReport(std::move(episodes), run ? run->runner().ReportOptions() : EvalOptions{},
                      "scene " + scenario.name + " (" + scenario.drive.typology + ") seeds " +
                          seed_list + "; noise " + noise + "; " + weights,
                      {{"scenario", spec.scenario}, {"seeds", seed_list}, {"noise", noise}});
  report.files = run ? run->Outcome("").files : std::vector<std::string>{spec.scenario};
  return report;
}

}  // namespace codiff::pipeline::drive
