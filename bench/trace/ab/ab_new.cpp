#define AB_MAKE makeNew
#include "bench/trace/ab/ab_tracer.inc"
