#pragma once
// What a model run in OpenCOOD writes on a codiff dataset, read for codiff's evaluator.
//
// OpenCOOD's `opencood/tools/inference.py --save_npy` saves, per test sample index i (the
// dataset's __getitem__ index, shuffle off), into <model_dir>/npy:
//   %04d_pred.npy   predicted box corners after NMS, N x 8 x 3, in the ego's LiDAR frame
//   %04d_gt.npy     its ground truth, M x 8 x 3 (older versions: %04d_gt.npy_test.npy)
//   %04d_pcd.npy    the ego's points (not read)
// and no scores; a scored run adds %04d_score.npy (N floats) with one line (docs/opencood.md).
//
// OpenCOOD's conventions, as its code has them:
//   samples   BaseDataset.__init__: scenario folders of the split sorted by name; a scenario's
//             agent folders sorted by name as strings ("10" before "2"), and when the first is
//             an RSU (a negative id) that one moved to the end; the first of that list is the
//             ego; its .yaml names (without "additional"), sorted, are the timestamps; index i
//             runs over scenarios, then timestamps (len_record).
//   frame     the ego's lidar_pose frame in CARLA's left-handed world: x forward, y right, z up.
//   corners   box_utils.boxes_to_corners_3d: local (±l/2, ±w/2, ±h/2) as
//             0 (+,-,-) 1 (+,+,-) 2 (-,+,-) 3 (-,-,-) and 4..7 the same with +h/2, rotated by
//             the heading about z: 0-1 is the front edge, 4-7 the top.
// codiff's frame is right-handed (y left), so a corner (x, y, z) of OpenCOOD's is (x, -y, z).

#include <array>
#include <cstddef>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "pipeline/bev_box.h"
#include "pipeline/evaluator.h"

namespace codiff::pipeline {

/// One sample of OpenCOOD's loader over a split folder.
struct OpenCoodSample {
  std::size_t index = 0;
  std::string scenario;  ///< folder name
  int ego = 0;           ///< the ego agent's id (its folder name)
  std::string stamp;     ///< the timestamp, "000042"
  /// "sample 3 (spider, ego 0, 000000)": how messages name it.
  std::string Describe() const;
};

/// The samples of OpenCOOD's loader over `split_dir` (its `validate_dir`) in its index order.
/// @throws codiff::Error for a missing folder, a scenario without agent folders, or an agent
///         folder whose name is not an integer where OpenCOOD reads it as one.
std::vector<OpenCoodSample> OpenCoodSamples(const std::string& split_dir);

/// `box` (codiff's ego frame) as OpenCOOD's 8 corners in its frame (CARLA's, y right).
std::array<Eigen::Vector3d, 8> OpenCoodCorners(const Box3d& box);

/// The box whose OpenCOOD corners (24 numbers: corner-major, x y z, OpenCOOD's frame) these are,
/// in codiff's frame: the centre is their mean, length and heading from the front edge (0-1-4-5)
/// to the back one, width across, height from bottom (0-3) to top (4-7). `where` names the box.
/// @throws codiff::Error for corners of the other handedness (the box's left side on its right:
///         a y flip of one frame's corners that did not reorder them) or with the top below the
///         bottom.
Box3d BoxFromOpenCoodCorners(const double* corners, const std::string& where);

struct OpenCoodOptions {
  /// Without %04d_score.npy files, take every box as score 1 in the order its file lists it
  /// (OpenCOOD saves boxes after NMS by descending score): exact for per-frame ("local")
  /// sorting only. False: such a folder is refused.
  bool allow_unscored = false;
  /// Partners whose points make a box visible: OpenCOOD's COM_RANGE, the agents its loader
  /// hands the model.
  double comm_range = 70.0;
  /// m: how far a corner of OpenCOOD's ground truth may lie from the testbed's box (float32
  /// files, poses in full precision).
  double gt_tolerance = 0.01;
};

/// What was read, and what the ground-truth check found.
struct OpenCoodResults {
  /// One per sample, id "SCENARIO:STAMP" (episodes are scenarios): the detections, and the
  /// testbed's ground truth of the mapped frame (visible, class, ego points), in codiff's frame.
  std::vector<EvalFrame> frames;
  std::vector<OpenCoodSample> samples;
  std::size_t scenarios = 0;
  bool scored = false;
  std::size_t gt_boxes = 0;    ///< OpenCOOD ground-truth boxes, each matched to a testbed box
  std::size_t ego_boxes = 0;   ///< of them, the ego's own vehicle (a partner saw it)
  double max_deviation = 0.0;  ///< m, the largest corner distance of a matched box
  double gt_tolerance = 0.0;   ///< m, the largest allowed (OpenCoodOptions::gt_tolerance)
  /// Visible testbed boxes OpenCOOD's ground truth leaves out (its z range [-3, 1] m in the
  /// LiDAR frame drops tall vehicles; its agent limit drops partners): scored here, not there.
  std::size_t not_in_opencood_gt = 0;

  /// Lines for the terminal: what was read and what the check found.
  std::string Summary(const std::string& npy_dir, const std::string& split_dir) const;
  /// What Summary says, and each sample's frame ("sample_frames": index, scenario, ego, stamp).
  nlohmann::ordered_json Json(const std::string& npy_dir, const std::string& split_dir) const;
};

/// Reads OpenCOOD's saved results in `npy_dir` for the dataset split `split_dir` (written by
/// `codiff simulate`, or any OPV2V-layout folder with codiff's side files), mapping each sample
/// to its frame as OpenCOOD's loader does and checking the mapping: every box of %04d_gt.npy
/// must be a testbed box of that frame (the ego's own vehicle included, which the testbed does
/// not score) to within options.gt_tolerance at every corner.
/// @throws codiff::Error naming the file (and sample) for a missing or extra file, a score file
///         missing beside a pred file when others have theirs, a file that is not N x 8 x 3
///         finite corners, a ground-truth box without its testbed box, or unscored files without
///         options.allow_unscored.
OpenCoodResults ReadOpenCoodResults(const std::string& npy_dir, const std::string& split_dir,
                                    const OpenCoodOptions& options = {});

}  // namespace codiff::pipeline
