//! `gazegrasp_core::console::LineAssembler` on arbitrary byte streams, every
//! completed line handed to `parse`.
//!
//! Oracle: the lines agree with a reference model — split the stream at
//! `\n`; a line of more than `N` bytes (its `\r` included) is `TooLong`;
//! otherwise one trailing `\r` is dropped and the rest is `Text` when it is
//! ASCII, `NotText` when it is not. Checked for a small and a large buffer.
#![no_main]

use gazegrasp_core::console::{Line, LineAssembler, ParseError, parse};
use libfuzzer_sys::fuzz_target;

#[derive(Debug, PartialEq)]
enum Expected {
    Text(Vec<u8>),
    Bad(ParseError),
}

fn model(data: &[u8], n: usize) -> Vec<Expected> {
    let mut out = Vec::new();
    let mut parts: Vec<&[u8]> = data.split(|&b| b == b'\n').collect();
    // The bytes after the last `\n` are an unfinished line.
    parts.pop();
    for raw in parts {
        if raw.len() > n {
            out.push(Expected::Bad(ParseError::TooLong));
            continue;
        }
        let body = raw.strip_suffix(b"\r").unwrap_or(raw);
        if body.is_ascii() {
            out.push(Expected::Text(body.to_vec()));
        } else {
            out.push(Expected::Bad(ParseError::NotText));
        }
    }
    out
}

fn run<const N: usize>(data: &[u8]) {
    let mut a = LineAssembler::<N>::new();
    let mut got = Vec::new();
    for &b in data {
        match a.push(b) {
            None => {}
            Some(Line::Text(s)) => {
                assert!(s.len() <= N);
                let _ = parse(s);
                got.push(Expected::Text(s.as_bytes().to_vec()));
            }
            Some(Line::Bad(e)) => got.push(Expected::Bad(e)),
        }
    }
    assert_eq!(got, model(data, N), "N = {N}");
}

fuzz_target!(|data: &[u8]| {
    run::<8>(data);
    run::<128>(data);
});
