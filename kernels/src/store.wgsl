// store: accumulate finished paths into the film (sum, odd/even sums, count); non-finite
// samples are counted and dropped (mirrors store.rs). Thread j < period adds paths j,
// j + period, j + 2 period, ... in that order: the driver lays a batch out so that those
// share one pixel (batch word 0 = period; 0 means one path per thread), which gives every
// pixel the CPU's order of additions without atomics.
// #import frame

fn store_kernel(i: u32) {
    let n = work_len();
    var period = batch_word(0u);
    if period == 0u {
        period = n;
    }
    if i >= period {
        return;
    }
    var bad = 0u;
    for (var k = i; k < n; k += period) {
        let l = paths_radiance(k);
        if !is_finite4(l) {
            bad += 1u;
            continue;
        }
        let px = paths_pixel(k);
        set_film_sum(px, film_sum(px) + l);
        if (paths_sample(k) & 1u) == 1u {
            set_film_sum_odd(px, film_sum_odd(px) + l);
        } else {
            set_film_sum_even(px, film_sum_even(px) + l);
        }
        set_film_count(px, film_count(px) + 1u);
    }
    count_add(CNT_BAD_SAMPLES_DROPPED, bad);
}
