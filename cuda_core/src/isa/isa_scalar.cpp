// The scalar build (compiled with BBH_NO_SIMD: the plain loops the CUDA device runs) of the core's traversals (see isa_impl.inc and cpu_isa.h).
#define BBH_ISA_NS bbh_scalar
#define BBH_ISA_SUFFIX scalar
#define BBH_ISA_ALL_TRAVERSALS 1
#include "isa_impl.inc"
