// Functions compiled twice (private): for AVX2 and for any x86-64, the clone the CPU runs
// chosen when the library loads (GCC's target_clones on glibc; elsewhere one plain
// build). AVX2 takes eight floats (four doubles) a step where SSE2 takes four (two), and
// its three-operand forms save the copies SSE2 needs. Not FMA, which would round
// differently: the results do not depend on which clone runs, to the bit. (That is
// all it promises: two VMs with the same packages moved two PKA pairs; README.)
#pragma once

// Where the clones (and a kernel chosen by the CPU, as volume.cpp's sums) are built: GCC
// on x86-64 Linux, whose loader picks a clone (glibc ifunc). One condition for all.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && defined(__linux__)
#define SURFALIGN_CLONES 1
#else
#define SURFALIGN_CLONES 0
#endif

#if SURFALIGN_CLONES
#define SURFALIGN_WIDE __attribute__((target_clones("avx2", "default")))
#else
#define SURFALIGN_WIDE
#endif

// The same for the bit counts of the start cliques' search, where the CPU has POPCNT
// (any x86-64 of the last fifteen years): GCC makes the branch-free count one instruction.
#if SURFALIGN_CLONES && !defined(__POPCNT__)
#define SURFALIGN_POPCNT __attribute__((target_clones("popcnt", "default")))
#else
#define SURFALIGN_POPCNT
#endif
