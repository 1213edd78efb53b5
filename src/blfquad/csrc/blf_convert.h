/*
 * blf_convert.h - blfquad's float64 vectors to and from the law's float32 records, for the
 * host-side doors (blf_host.c, oot_host.c); the records are float arrays in the vectors'
 * order (blf_records.h).  Not part of the firmware app.
 */
#ifndef BLF_CONVERT_H
#define BLF_CONVERT_H

/* n doubles rounded to floats into the record at dst */
static inline void blf_narrow(const double *src, void *dst, unsigned n)
{
    float *d = (float *)dst;
    for (unsigned i = 0; i < n; i++)
        d[i] = (float)src[i];
}

/* the record's n floats widened to doubles */
static inline void blf_widen(const void *src, double *dst, unsigned n)
{
    const float *s = (const float *)src;
    for (unsigned i = 0; i < n; i++)
        dst[i] = (double)s[i];
}

#endif /* BLF_CONVERT_H */
