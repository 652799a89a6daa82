// Compiled with -Dsvodag=svodag_old against the old commit's headers.
#define AB_VOXELIZE voxelizeOld
#include "bench/voxelize/ab/ab_side.inc"
