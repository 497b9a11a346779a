/* Four floats as one vector (GCC/Clang vector extension: SSE on x86-64,
 * NEON on ARM): one premultiplied RGBA pixel, so that the footprint,
 * compositing and resampling loops handle a pixel per operation. */
#ifndef SPLATD_VEC4_H
#define SPLATD_VEC4_H

typedef float v4f __attribute__((vector_size(16)));

/* Unaligned loads and stores (memcpy: no alignment or aliasing
 * assumptions; compiles to one move). */
static inline v4f v4_load(const float *p)
{
    v4f v;
    __builtin_memcpy(&v, p, sizeof v);
    return v;
}

static inline void v4_store(float *p, v4f v)
{
    __builtin_memcpy(p, &v, sizeof v);
}

static inline v4f v4_set1(float x)
{
    return (v4f){x, x, x, x};
}

#endif
