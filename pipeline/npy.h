#pragma once
// NumPy's .npy files (numpy.lib.format), as other tools' outputs arrive: OpenCOOD's inference
// saves boxes, ground truth and points with np.save. A file is the magic "\x93NUMPY", a version
// byte pair (1.0: a 2-byte header length; 2.0 and 3.0: 4 bytes), the little-endian header length,
// a Python dict literal {'descr': '<f4', 'fortran_order': False, 'shape': (N, 8, 3), } padded
// with spaces and ending in '\n', then the data.
//
// Read: little-endian float32 ('<f4') and float64 ('<f8') in C order, the dtypes of boxes and
// scores; anything else (ints, big-endian, Fortran order, pickled objects) is refused with a
// message naming the file and field, never reinterpreted.

#include <cstddef>
#include <string>
#include <vector>

namespace codiff::pipeline {

struct NpyArray {
  std::vector<std::size_t> shape;  ///< () for a scalar
  std::vector<double> data;        ///< every element, C order, widened to double
  std::string descr;               ///< '<f4' or '<f8' as the file said

  /// "(3, 8, 3)", as NumPy prints a shape.
  std::string ShapeText() const;
};

/// Parses the bytes of a .npy file; `name` stands for the file in messages.
/// @throws codiff::Error naming the file and field: bad magic, unknown version, a malformed or
///         truncated header, another dtype or order, data shorter or longer than the shape says.
NpyArray ParseNpy(const std::string& bytes, const std::string& name);

/// ParseNpy of the file at `path`. @throws codiff::Error as ParseNpy, or if it cannot be read.
NpyArray ReadNpy(const std::string& path);

/// Requires `array`'s shape to be `expected`, where -1 stands for any length (N x 8 x 3 boxes are
/// {-1, 8, 3}); `what` names the expectation in the message ("N x 8 x 3 box corners").
/// @throws codiff::Error "NAME: shape (3, 8, 2): expected N x 8 x 3 box corners".
void RequireShape(const NpyArray& array, const std::vector<long long>& expected,
                  const std::string& what, const std::string& name);

/// @throws codiff::Error naming the first element that is NaN or infinite by its index
///         ("NAME: element [2, 5, 1] is nan: expected finite numbers").
void RequireFinite(const NpyArray& array, const std::string& name);

}  // namespace codiff::pipeline
