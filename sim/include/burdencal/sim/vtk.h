// VTK output for ParaView: legacy ASCII POLYDATA files (the "vtk DataFile Version 3.0" format
// every ParaView and VisIt reads). Spheres are points with a `radius` scalar (show them with
// ParaView's Glyph filter, scale by radius); a trajectory is one polyline with its time and
// speed per point. Written to a temporary name and renamed.
#pragma once

#include <string>
#include <vector>

#include "burdencal/sim/contact.h"

namespace burdencal::sim {

struct VtkScalar {
  std::string name;            // no spaces
  std::vector<double> values;  // one per point
};

// Points with their radius and any further per-point scalars.
void WriteVtkSpheres(const std::string& path, const std::vector<Vec3>& x,
                     const std::vector<double>& radius, const std::vector<VtkScalar>& scalars = {});

// One polyline through the points in order, with per-point scalars.
void WriteVtkPolyline(const std::string& path, const std::vector<Vec3>& points,
                      const std::vector<VtkScalar>& scalars);

}  // namespace burdencal::sim
