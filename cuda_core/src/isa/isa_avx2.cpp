// The avx2 build of the core's traversals (see isa_impl.inc and cpu_isa.h).
#define BBH_ISA_NS bbh_avx2
#define BBH_ISA_SUFFIX avx2
#define BBH_ISA_ALL_TRAVERSALS 0
#include "isa_impl.inc"
