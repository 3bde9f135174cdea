// The avx512 build of the core's traversals (see isa_impl.inc and cpu_isa.h).
#define BBH_ISA_NS bbh_avx512
#define BBH_ISA_SUFFIX avx512
#define BBH_ISA_ALL_TRAVERSALS 0
#include "isa_impl.inc"
