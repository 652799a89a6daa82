# Mesh generator for the scale benchmark: Loop subdivision of a real scan up
# to a triangle count (subdivide IN.(ply|off) OUT.ply --min-triangles N).
# CGAL wants -frounding-math; it stays on this target.
add_executable(subdivide subdivide.cpp)
target_link_libraries(subdivide PRIVATE CGAL::CGAL)
target_compile_options(subdivide PRIVATE -frounding-math)
