// Compiled with -Dsvodag=svodag_old against the old commit's headers.
#define AB_MAKE makeOld
#include "bench/trace/ab/ab_tracer.inc"
