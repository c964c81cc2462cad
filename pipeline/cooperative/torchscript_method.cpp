#include "pipeline/cooperative/torchscript_method.h"

#include <torch/script.h>

#include <cctype>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <utility>

#include "pipeline/cooperative/fusion.h"
#include "pipeline/cooperative/methods.h"
#include "pipeline/fusion/feature_map_impl.h"
#include "sim/base/error.h"

namespace codiff::pipeline {

namespace {

namespace fs = std::filesystem;

constexpr const char* kPointsSchema =
    "forward(self, ego_points: Tensor, sender_points: List[Tensor], ages: Tensor) -> Tensor";
constexpr const char* kFeaturesSchema =
    "forward(self, ego_map: Tensor, sender_maps: Tensor, masks: Tensor, ages: Tensor) -> Tensor";

// The first line of a libtorch message (they carry source excerpts and backtraces below it).
std::string FirstLine(const std::string& text) {
  const std::size_t newline = text.find('\n');
  return newline == std::string::npos ? text : text.substr(0, newline);
}

// What an error forward raised says, in one line. One raised inside the scripted code opens with
// the interpreter's "The following operation failed in the TorchScript interpreter." and its
// tracebacks, the original code's last: its last frame (File "mine.py", line 9, in forward),
// the excerpt marked "<--- HERE" (indented source lines around it), then the error itself
// ("builtins.ValueError: ..."); that error and that frame.
std::string ErrorLine(const std::string& text) {
  const std::size_t here = text.rfind("<--- HERE");
  const std::size_t from = here == std::string::npos ? here : text.find('\n', here);
  if (text.rfind("The following operation failed", 0) != 0 || from == std::string::npos) {
    return FirstLine(text);
  }
  std::string error;
  std::istringstream rest(text.substr(from + 1));
  for (std::string line; std::getline(rest, line);) {
    const bool source =
        error.empty() && (line.empty() || std::isspace(static_cast<unsigned char>(line[0])) != 0);
    if (!source && !line.empty()) error += (error.empty() ? "" : " ") + line;
  }
  if (error.empty()) return FirstLine(text);
  const std::size_t file = text.rfind("File \"", here);
  if (file == std::string::npos) return error;
  return error + " (" + text.substr(file, text.find('\n', file) - file) + ")";
}

// A forward whose schema is not the signature's (`features`: four tensors, else points: a
// tensor, a list of tensors, a tensor): the schema as TorchScript prints it.
void CheckSchema(const c10::FunctionSchema& schema, bool features, const std::string& file) {
  const std::vector<c10::Argument>& args = schema.arguments();  // args[0] is self
  const auto tensor = [](const c10::Argument& a) {
    return a.type()->isSubtypeOf(*c10::TensorType::get());
  };
  const bool returns = schema.returns().size() == 1 && tensor(schema.returns()[0]);
  const bool ok = features ? args.size() == 5 && tensor(args[1]) && tensor(args[2]) &&
                                 tensor(args[3]) && tensor(args[4]) && returns
                           : args.size() == 4 && tensor(args[1]) &&
                                 args[2].type()->isSubtypeOf(*c10::ListType::ofTensors()) &&
                                 tensor(args[3]) && returns;
  if (!ok) {
    std::ostringstream got;
    got << schema;
    throw MakeError(file, ": codiff_signature '", features ? "features" : "points", "' needs ",
                    features ? kFeaturesSchema : kPointsSchema, ", got ", FirstLine(got.str()));
  }
}

// A loaded module and the signature it has.
struct LoadedModule {
  std::shared_ptr<torch::jit::Module> module;
  bool features = false;  ///< codiff_signature "features", else "points"
};

// The module in `file`, checked against the signature its codiff_signature names.
LoadedModule LoadModule(const std::string& file) {
  if (!fs::is_regular_file(file)) throw MakeError(file, ": no such file");
  auto module = std::make_shared<torch::jit::Module>();
  try {
    *module = torch::jit::load(file, torch::kCPU);
  } catch (const std::exception& e) {
    throw MakeError(file, ": not a TorchScript file (torch.jit.save of torch.jit.script(...)): ",
                    FirstLine(e.what()));
  }
  module->eval();
  if (!module->hasattr("codiff_signature") || !module->attr("codiff_signature").isString()) {
    throw MakeError(file,
                    ": no codiff_signature: set the str attribute codiff_signature = \"points\" "
                    "or \"features\" in the module's __init__");
  }
  const std::string signature = module->attr("codiff_signature").toStringRef();
  if (signature != "points" && signature != "features") {
    throw MakeError(file, ": codiff_signature: expected \"points\" or \"features\", got \"",
                    signature, "\"");
  }
  const auto forward = module->find_method("forward");
  if (!forward) throw MakeError(file, ": no forward method");
  const bool features = signature == "features";
  CheckSchema(forward->function().getSchema(), features, file);
  return {module, features};
}

// A sweep as [N, 4] float32 (x, y, z, intensity), each point moved by X (the identity for the
// ego's own).
at::Tensor PointsTensor(const lidar::PointCloud* cloud, const Eigen::Isometry3d& X) {
  const std::int64_t n = cloud == nullptr ? 0 : static_cast<std::int64_t>(cloud->size());
  at::Tensor out = torch::empty({n, 4}, torch::kFloat32);
  auto o = out.accessor<float, 2>();
  for (std::int64_t i = 0; i < n; ++i) {
    const auto k = static_cast<std::size_t>(i);
    const Eigen::Vector3d p = X * Eigen::Vector3d(cloud->x[k], cloud->y[k], cloud->z[k]);
    o[i][0] = static_cast<float>(p.x()), o[i][1] = static_cast<float>(p.y());
    o[i][2] = static_cast<float>(p.z()), o[i][3] = cloud->intensity[k];
  }
  return out;
}

// forward on `inputs`, its failure as one line naming `where`; the tensor it returned, or one
// error saying what it returned instead.
at::Tensor Call(torch::jit::Module* module, std::vector<c10::IValue> inputs,
                const std::string& where) {
  c10::IValue out;
  try {
    out = module->forward(std::move(inputs));
  } catch (const std::exception& e) {
    throw MakeError(where, ": forward failed: ", ErrorLine(e.what()));
  }
  if (!out.isTensor()) {
    throw MakeError(where, ": forward returned a ", out.tagKind(), ", not a Tensor");
  }
  return out.toTensor();
}

// "Float [1, 7]": a tensor as an error names it.
std::string Described(const at::Tensor& t) {
  std::ostringstream text;
  text << t.scalar_type() << " " << t.sizes();
  return text.str();
}

void RequireFinite(const at::Tensor& t, const std::string& where) {
  if (!torch::isfinite(t).all().item<bool>()) {
    throw MakeError(where, ": forward returned a NaN or infinite value");
  }
}

// The module's boxes: a finite floating [B, 8] tensor, or one error saying what it returned and
// what was expected (`or_else`: what a features method may return instead).
std::vector<Detection> BoxesOf(const at::Tensor& t, const std::string& where,
                               const std::string& or_else = "") {
  if (!t.is_floating_point() || t.dim() != 2 || t.size(1) != 8) {
    throw MakeError(where, ": forward returned ", Described(t),
                    ", expected a floating [B, 8] tensor (x, y, z, l, w, h, yaw, score)", or_else);
  }
  const at::Tensor rows = t.to(torch::kFloat64).contiguous();
  RequireFinite(rows, where);
  const auto r = rows.accessor<double, 2>();
  std::vector<Detection> boxes(static_cast<std::size_t>(rows.size(0)));
  for (std::int64_t i = 0; i < rows.size(0); ++i) {
    Detection& d = boxes[static_cast<std::size_t>(i)];
    d.box.center = {r[i][0], r[i][1], r[i][2]};
    d.box.size = {r[i][3], r[i][4], r[i][5]};
    d.box.yaw = r[i][6], d.score = r[i][7];
  }
  return boxes;
}

// One frame through a points module: the senders' points moved into E with the poses the ego
// believes, their ages, the call, its boxes.
std::vector<Detection> ForwardPoints(torch::jit::Module* module, const std::string& where,
                                     const FusionInput& in) {
  const c10::InferenceMode inference;
  c10::List<at::Tensor> senders;
  at::Tensor ages = torch::empty({static_cast<std::int64_t>(in.senders.size())}, torch::kFloat32);
  for (std::size_t j = 0; j < in.senders.size(); ++j) {
    const FusionInput::Sender& s = in.senders[j];
    senders.push_back(PointsTensor(s.cloud, EgoFromSender(in.ego_pose, s.pose)));
    ages[static_cast<std::int64_t>(j)] = static_cast<float>(s.age_s);
  }
  return BoxesOf(
      Call(module,
           {PointsTensor(in.ego_cloud, Eigen::Isometry3d::Identity()), std::move(senders), ages},
           where),
      where);
}

// One frame through a features module: the maps warped into the ego's grid, the call, and its
// boxes, or the fused map it returned decoded by the run's heads (in G, then moved to E).
std::vector<Detection> ForwardFeatures(torch::jit::Module* module, const std::string& where,
                                       const FusionInput& in) {
  if (in.maps == nullptr || in.maps->empty() || in.detector == nullptr) {
    throw MakeError(where, ": no feature maps handed over (a features method needs the runner's)");
  }
  const fusion::WarpedMaps::Impl& maps = *in.maps->impl();
  const c10::InferenceMode inference;
  // Its own copy of the ego's map, which the other feature methods fuse too: an in-place op in
  // forward cannot reach theirs. The senders' are warped for this call alone.
  const at::Tensor ego = maps.ego.clone();
  const at::Tensor out = Call(module, {ego, maps.senders, maps.masks, maps.ages}, where);
  std::ostringstream shape;
  shape << ego.sizes();
  if (out.dim() != 4) return BoxesOf(out, where, " or a fused map " + shape.str() + " as ego_map");
  if (!out.is_floating_point() || out.sizes() != ego.sizes()) {
    throw MakeError(where, ": forward returned ", Described(out),
                    ", expected a floating fused map ", shape.str(),
                    " as ego_map or a floating [B, 8] tensor of boxes");
  }
  auto fused = std::make_shared<fusion::FeatureMap::Impl>();
  fused->features = out[0].to(torch::kFloat32).contiguous();
  RequireFinite(fused->features, where);
  std::vector<Detection> boxes =
      fusion::DecodeFusedMap(*in.detector, fusion::FeatureMap(std::move(fused)));
  GroundToLidar(in.ego_sensor_height, &boxes);
  return boxes;
}

// name -> the file it was loaded from, as given and canonical.
struct Loaded {
  std::string file, canonical;
};
std::map<std::string, Loaded>& LoadedMethods() {
  static std::map<std::string, Loaded> loaded;
  return loaded;
}
std::mutex& LoadedMutex() {
  static std::mutex mutex;
  return mutex;
}

// Registers `name` from `file`, or checks that it was registered from this very file.
void Register(const std::string& name, const std::string& file) {
  std::error_code ec;
  const std::string canonical = fs::weakly_canonical(fs::absolute(file), ec).string();
  const std::lock_guard<std::mutex> lock(LoadedMutex());
  if (const auto it = LoadedMethods().find(name); it != LoadedMethods().end()) {
    if (it->second.canonical == canonical) return;
    throw MakeError("'", name, "' was loaded from ", it->second.file,
                    " in this process; another file needs another name");
  }
  const LoadedModule loaded = LoadModule(file);
  MethodInfo info;
  info.name = name;
  info.message = loaded.features ? MessageKind::kFeatures : MessageKind::kPoints;
  info.summary =
      std::string("TorchScript ") + (loaded.features ? "features" : "points") + " method " + file;
  info.fuse = [module = loaded.module, features = loaded.features, name,
               file](const FusionInput& in) {
    const std::string where = "method '" + name + "' at frame " + in.frame + " (" + file + ")";
    return features ? ForwardFeatures(module.get(), where, in)
                    : ForwardPoints(module.get(), where, in);
  };
  RegisterCooperativeMethod(std::move(info));
  LoadedMethods()[name] = {file, canonical};
}

}  // namespace

std::vector<std::string> ResolveMethodFiles(const std::vector<std::string>& methods,
                                            const std::string& what) {
  std::vector<std::string> names;
  for (const std::string& entry : methods) {
    const std::size_t eq = entry.find('=');
    if (eq == std::string::npos) {
      names.push_back(entry);
      continue;
    }
    const std::string name = entry.substr(0, eq), file = entry.substr(eq + 1);
    try {
      if (file.empty()) throw MakeError("no file after '='");
      Register(name, file);
    } catch (const Error& e) {
      throw MakeError(what, ": '", entry, "': ", e.what());
    }
    names.push_back(name);
  }
  return names;
}

std::string TorchScriptMethodFile(const std::string& name) {
  const std::lock_guard<std::mutex> lock(LoadedMutex());
  const auto it = LoadedMethods().find(name);
  return it == LoadedMethods().end() ? "" : it->second.file;
}

}  // namespace codiff::pipeline
