//! Batch evaluation over many configurations, split across threads.
//!
//! Item `k` reads `inputs[k·n..(k+1)·n]` and writes `outputs[k·stride..(k+1)·stride]`; the
//! output is divided with `chunks_mut`, so each thread owns a disjoint slice and no `unsafe`
//! is needed.

use crate::error::KinematicsError;

/// Items per thread below which a thread is not worth starting.
const ITEMS_PER_THREAD: usize = 2048;

/// Threads to use for `items` items on this machine.
pub fn threads_for(items: usize) -> usize {
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    cores.min(items.div_ceil(ITEMS_PER_THREAD)).max(1)
}

/// Runs `f(input, output)` for every item on up to `threads` threads. On failure returns the
/// lowest failing item index with its error.
pub fn for_each<F>(
    inputs: &[f64],
    n: usize,
    outputs: &mut [f64],
    stride: usize,
    threads: usize,
    f: F,
) -> Result<(), (usize, KinematicsError)>
where
    F: Fn(&[f64], &mut [f64]) -> Result<(), KinematicsError> + Sync,
{
    if n == 0 || stride == 0 {
        return Ok(());
    }
    let items = (inputs.len() / n).min(outputs.len() / stride);
    let run = |first: usize, ins: &[f64], outs: &mut [f64]| -> Result<(), (usize, KinematicsError)> {
        for (k, (q, dst)) in ins.chunks_exact(n).zip(outs.chunks_exact_mut(stride)).enumerate() {
            f(q, dst).map_err(|e| (first + k, e))?;
        }
        Ok(())
    };
    let threads = threads.clamp(1, items.max(1));
    if threads == 1 {
        return run(0, &inputs[..items * n], &mut outputs[..items * stride]);
    }
    let per = items.div_ceil(threads);
    std::thread::scope(|s| {
        let handles: Vec<_> = inputs[..items * n]
            .chunks(per * n)
            .zip(outputs[..items * stride].chunks_mut(per * stride))
            .enumerate()
            .map(|(t, (ins, outs))| s.spawn(move || run(t * per, ins, outs)))
            .collect();
        // Join every thread; the first error in item order wins.
        let mut first_error = None;
        for h in handles {
            let r = h.join().unwrap_or_else(|p| std::panic::resume_unwind(p));
            if let (Err(e), None) = (r, &first_error) {
                first_error = Some(e);
            }
        }
        first_error.map_or(Ok(()), Err)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_item_is_written_once_in_order_whatever_the_thread_count() {
        let items = 10_001;
        let inputs: Vec<f64> = (0..2 * items).map(|v| v as f64).collect();
        for threads in [1, 2, 3, 7] {
            let mut out = vec![f64::NAN; 3 * items];
            for_each(&inputs, 2, &mut out, 3, threads, |q, dst| {
                dst.copy_from_slice(&[q[0], q[1], q[0] + q[1]]);
                Ok(())
            })
            .unwrap();
            for k in 0..items {
                let (a, b) = ((2 * k) as f64, (2 * k + 1) as f64);
                assert_eq!(&out[3 * k..3 * k + 3], &[a, b, a + b], "threads {threads}, item {k}");
            }
        }
    }

    #[test]
    fn the_lowest_failing_item_is_reported() {
        let inputs: Vec<f64> = (0..5000).map(|v| v as f64).collect();
        let mut out = vec![0.0; 5000];
        let err = for_each(&inputs, 1, &mut out, 1, 4, |q, _| {
            if q[0] >= 1234.0 {
                Err(KinematicsError::NonFinite {
                    what: "q",
                    index: 0,
                    value: q[0],
                })
            } else {
                Ok(())
            }
        })
        .unwrap_err();
        assert_eq!(err.0, 1234);
    }
}
