#define AB_VOXELIZE voxelizeNew
#include "bench/voxelize/ab/ab_side.inc"
