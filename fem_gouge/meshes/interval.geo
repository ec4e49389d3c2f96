// Graded 1-D mesh of the gouge layer y in [-L, L] (fem_gouge.mesh.interval_mesh reads this file).
// Cells have size h_min in |y| < fine_width, grow linearly over the next half of the remaining
// distance to the boundary, and have size h_max beyond.  y = 0 is a mesh vertex (Point 2).
// Parameters are ONELAB constants: fem_gouge sets them from the scenario's [mesh] table; from the
// command line: gmsh interval.geo -1 -setnumber h_min 1e-3 -o band.msh
DefineConstant[
  L = {1.0, Name "Parameters/L"},
  h_min = {2e-3, Name "Parameters/h_min"},
  h_max = {2e-2, Name "Parameters/h_max"},
  fine_width = {0.3, Name "Parameters/fine_width"}
];
Point(1) = {-L, 0, 0};
Point(2) = {0, 0, 0};
Point(3) = {L, 0, 0};
Line(1) = {2, 1};   // both lines start at y = 0, so the two halves mirror exactly
Line(2) = {2, 3};
Physical Curve("layer", 1) = {1, 2};
Physical Point("bottom", 1) = {1};
Physical Point("top", 2) = {3};

// size field: distance to y = 0, thresholded
Field[1] = Distance;
Field[1].PointsList = {2};
Field[2] = Threshold;
Field[2].InField = 1;
Field[2].SizeMin = h_min;
Field[2].SizeMax = h_max;
Field[2].DistMin = fine_width;
Field[2].DistMax = fine_width + 0.5 * (L - fine_width);
Background Field = 2;
Mesh.MeshSizeExtendFromBoundary = 0;
Mesh.MeshSizeFromPoints = 0;
Mesh.MeshSizeFromCurvature = 0;
// the size field's integral along curves to 1e-6 (default 1e-9): nodes move by < 1e-4 h_min,
// 1-D meshing takes a tenth of the time
Mesh.LcIntegrationPrecision = 1e-6;
