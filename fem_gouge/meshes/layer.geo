// Graded 2-D mesh of the gouge layer [0, W] x [-L, L] (fem_gouge.mesh.layer_mesh reads this file);
// x along the slip direction, y across the layer.  The grading in y is the one of interval.geo:
// size h_min in |y| < fine_width, growing linearly over the next half of the remaining distance
// to the boundary, h_max beyond.  y = 0 is a line of the mesh; the two halves mirror exactly.
//   nx > 0  structured: the graded left edge x = 0 extruded along x in nx equal layers (cells
//           h_x = W/nx by the graded h_y; the nodes of every vertical line are those of the 1-D
//           interval mesh)
//   nx = 0  unstructured: isotropic cells of the same graded size everywhere
//   periodic = 1 (unstructured) copies the mesh of the edge x = 0 onto x = W (a gmsh periodic
//           constraint), so that the nodes of the two ends match (structured meshes have that
//           by construction: every vertical line of nodes is the same)
//   quad = 1 recombines the triangles into quadrilaterals (Blossom; gmsh 4.8's frontal-Delaunay
//           for quads, Mesh.Algorithm = 8, crashes on this geometry).
// From the command line: gmsh layer.geo -2 -setnumber nx 40 -setnumber quad 1 -o layer.msh
DefineConstant[
  W = {0.5, Name "Parameters/W"},
  L = {1.0, Name "Parameters/L"},
  h_min = {1e-2, Name "Parameters/h_min"},
  h_max = {5e-2, Name "Parameters/h_max"},
  fine_width = {0.3, Name "Parameters/fine_width"},
  nx = {0, Name "Parameters/nx"},
  quad = {0, Name "Parameters/quad"},
  periodic = {0, Name "Parameters/periodic"}
];
Point(1) = {0, -L, 0};
Point(2) = {0, 0, 0};
Point(3) = {0, L, 0};
Line(1) = {2, 1};   // both edge lines start at y = 0, as in interval.geo
Line(2) = {2, 3};

// size field: |y|, the distance to the mid-plane, thresholded as in interval.geo
Field[1] = MathEval;
Field[1].F = "Fabs(y)";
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

If (nx > 0)
  If (quad)
    bottom[] = Extrude {W, 0, 0} { Curve{1}; Layers{nx}; Recombine; };
    top[] = Extrude {W, 0, 0} { Curve{2}; Layers{nx}; Recombine; };
  Else
    bottom[] = Extrude {W, 0, 0} { Curve{1}; Layers{nx}; };
    top[] = Extrude {W, 0, 0} { Curve{2}; Layers{nx}; };
  EndIf
  Physical Surface("layer", 1) = {bottom[1], top[1]};
Else
  Point(4) = {W, 0, 0};
  Point(5) = {W, -L, 0};
  Point(6) = {W, L, 0};
  Line(3) = {2, 4};
  Line(4) = {1, 5};
  Line(5) = {5, 4};
  Line(6) = {4, 6};
  Line(7) = {6, 3};
  Curve Loop(1) = {1, 4, 5, -3};
  Plane Surface(1) = {1};
  Curve Loop(2) = {3, 6, 7, -2};
  Plane Surface(2) = {2};
  If (periodic)
    Periodic Curve {5, 6} = {1, 2} Translate {W, 0, 0};
  EndIf
  If (quad)
    Mesh.RecombineAll = 1;
  EndIf
  Physical Surface("layer", 1) = {1, 2};
EndIf
