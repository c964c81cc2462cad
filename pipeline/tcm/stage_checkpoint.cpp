#include "pipeline/tcm/stage_checkpoint.h"

#include <filesystem>

#include "pipeline/detector/network.h"
#include "sim/base/error.h"

namespace codiff::pipeline::tcm {

void SaveStageCheckpoint(const Detector& detector, const std::string& path,
                         const StreamRecord& stream, torch::optim::Adam& adam, std::int64_t step,
                         const std::string& stage,
                         const std::function<void(torch::serialize::OutputArchive*)>& more) {
  net::SaveArchive(detector, path, [&](torch::serialize::OutputArchive* archive) {
    net::WriteStreamRecord(stream, archive);
    torch::serialize::OutputArchive optimizer;
    adam.save(optimizer);
    archive->write("optimizer", optimizer);
    archive->write("step", c10::IValue(step));
    archive->write("tcm_stage", c10::IValue(stage));
    if (more) more(archive);
  });
}

std::int64_t LoadStageCheckpoint(Detector* detector, const std::string& path,
                                 const StreamRecord& stream, torch::optim::Adam* adam,
                                 const std::string& stage,
                                 const std::function<void(torch::serialize::InputArchive&)>& more) {
  std::int64_t step = 0;
  try {
    if (std::filesystem::is_regular_file(path)) {
      // The stage first: a checkpoint of another stage trains other parameters.
      torch::serialize::InputArchive peek;
      net::ReadArchiveFile(path, "checkpoint", &peek);
      c10::IValue stored;
      if (!peek.try_read("tcm_stage", stored)) {
        throw MakeError(path, ": not a checkpoint of codiff train tcm (no stage)");
      }
      if (stored.toStringRef() != stage) {
        throw MakeError(path, ": checkpoint of stage '", stored.toStringRef(), "', resumed as '",
                        stage, "'");
      }
    }
    torch::serialize::InputArchive archive = net::OpenCheckpoint(detector, path, stream);
    torch::serialize::InputArchive optimizer;
    c10::IValue read;
    archive.read("optimizer", optimizer);
    archive.read("step", read);
    adam->load(optimizer);
    if (more) more(archive);
    step = read.toInt();
  } catch (const c10::Error& e) {
    throw MakeError(path, ": not a readable checkpoint: ", e.what_without_backtrace());
  }
  net::Network(*detector).eval();
  return step;
}

}  // namespace codiff::pipeline::tcm
