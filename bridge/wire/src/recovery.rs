//! What a recovery query asked of a stream's cache (zenoh-ext's advanced publisher keeps
//! the last `kept` samples and answers `_sn=a..b` from them; it reports nothing itself, so
//! the bridge counts what each query could be sent).

/// Of the samples `_sn=a..b` asks for (either end open, both inclusive; no `_sn`: all of
/// them), how many the cache holds when `put` samples have gone out (numbered 0..put) and
/// it keeps the last `kept`: the window `[put − kept, put)`.
pub fn samples_held(parameters: &str, put: u64, kept: u64) -> u64 {
    let range = parameters.split(';').find_map(|kv| kv.strip_prefix("_sn=")).unwrap_or("..");
    let (a, b) = range.split_once("..").unwrap_or((range, range));
    let first = a.parse::<u64>().unwrap_or(0).max(put.saturating_sub(kept));
    let end = b.parse::<u64>().map_or(put, |b| (b + 1).min(put));
    end.saturating_sub(first)
}

#[cfg(test)]
mod tests {
    use super::samples_held;

    #[test]
    fn a_query_gets_what_the_window_still_holds_of_its_range() {
        // 10,000 put, the last 5,000 kept: 5000..=9999.
        assert_eq!(samples_held("_sn=9990..", 10_000, 5000), 10);
        assert_eq!(samples_held("_sn=9990..9994", 10_000, 5000), 5);
        assert_eq!(samples_held("_sn=100..", 10_000, 5000), 5000, "older than the window: only the window");
        assert_eq!(samples_held("_sn=100..200", 10_000, 5000), 0);
        assert_eq!(samples_held("_sn=9999", 10_000, 5000), 1, "one number: that sample");
        assert_eq!(samples_held("_sn=10000..", 10_000, 5000), 0, "not put yet");
        assert_eq!(samples_held("", 10_000, 5000), 5000, "no range: everything kept");
        assert_eq!(samples_held("_max=3;_sn=9998..", 10_000, 5000), 2);
        assert_eq!(samples_held("_sn=..", 30, 5000), 30, "fewer put than kept");
    }
}
