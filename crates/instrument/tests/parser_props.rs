//! No input makes the reply parser, the profile parser or the fault parser panic.

use proptest::prelude::*;
use regex::Regex;
use specula_instrument::reply::{Matcher, Verdict, capture, parse_number, parse_reply};
use specula_instrument::{Fault, Profile};

fn matchers() -> Vec<(Regex, Regex, Regex, Regex)> {
    vec![(
        Regex::new(r"^(?P<value>[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?)$").unwrap(),
        Regex::new("^ok$").unwrap(),
        Regex::new(r"^(?:error|ALARM):(?P<code>\d+)$").unwrap(),
        Regex::new(r"^\[MSG:.*\]$").unwrap(),
    )]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn arbitrary_reply_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600),
                                         term in prop_oneof![Just(b"\n".to_vec()), Just(b"\r\n".to_vec()), Just(b";".to_vec())]) {
        for (reply, ack, error, ignore) in matchers() {
            for m in [
                Matcher { reply: Some(&reply), ..Default::default() },
                Matcher { reply: Some(&reply), ack: Some(&ack), error: Some(&error), ignore: Some(&ignore) },
                Matcher { reply: None, ack: Some(&ack), error: Some(&error), ignore: None },
                Matcher::default(),
            ] {
                match parse_reply(&m, &term, &bytes) {
                    Verdict::Done(Some(line)) => {
                        prop_assert!(reply.is_match(&line));
                        let _ = capture(&reply, &line, Some("theta_i")).and_then(parse_number);
                    }
                    Verdict::Done(None) | Verdict::NeedMore | Verdict::Garbled(_) | Verdict::Error { .. } => {}
                }
            }
        }
    }

    #[test]
    fn arbitrary_text_replies_never_panic(text in "\\PC{0,200}") {
        let (reply, ack, error, ignore) = matchers().remove(0);
        let m = Matcher { reply: Some(&reply), ack: Some(&ack), error: Some(&error), ignore: Some(&ignore) };
        let mut bytes = text.into_bytes();
        bytes.push(b'\n');
        let _ = parse_reply(&m, b"\n", &bytes);
        let _ = parse_number(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn arbitrary_profiles_never_panic(text in "\\PC{0,400}") {
        let _ = Profile::from_toml_str(&text, "fuzz.toml");
    }

    #[test]
    fn mutated_default_profiles_never_panic(pos in 0usize..6000, junk in "\\PC{0,12}") {
        let base = specula_instrument::profile::DEFAULT_PROFILE_TOML;
        let pos = pos.min(base.len());
        let pos = (0..=pos).rev().find(|p| base.is_char_boundary(*p)).unwrap_or(0);
        let text = format!("{}{}{}", &base[..pos], junk, &base[pos..]);
        if let Err(e) = Profile::from_toml_str(&text, "fuzz.toml") {
            prop_assert!(!e.to_string().contains('\n'), "{}", e);
        }
    }

    #[test]
    fn arbitrary_fault_commands_never_panic(text in "\\PC{0,40}") {
        if let Ok((f, _)) = Fault::parse(&text) {
            let shown = f.to_string();
            prop_assert_eq!(Fault::parse(&shown).map(|p| p.0), Ok(f));
        }
    }
}
