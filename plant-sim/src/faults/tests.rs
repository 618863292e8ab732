use super::*;

fn frame() -> Measurements<f32> {
    Measurements {
        i_abc_a: [1.0, -0.5, -0.5],
        v_abc_v: [300.0, -150.0, -150.0],
        v_dc_v: 700.0,
    }
}

fn inject(fault: SensorFault, channel: usize) -> (Measurements<f32>, Measurements<f32>) {
    let mut j = Injector::new(10.0, 320.0, 700.0);
    let first = j.apply(&frame(), None);
    let mut next = frame();
    next.i_abc_a[0] = 2.0;
    next.v_dc_v = 710.0;
    let inj = Injection {
        fault,
        channel,
        ticks: 1,
    };
    (first, j.apply(&next, Some(&inj)))
}

#[test]
fn each_injector_changes_what_it_should_and_nothing_else() {
    let (_, m) = inject(SensorFault::Spike { pu: -10.0 }, 3);
    assert_eq!(m.v_abc_v, [-3200.0, -150.0, -150.0]);
    assert_eq!(m.i_abc_a[0], 2.0);
    let (first, m) = inject(SensorFault::StuckLast, 0);
    assert_eq!(m.i_abc_a[0], first.i_abc_a[0]);
    assert_eq!(m.v_dc_v, 710.0);
    let (_, m) = inject(SensorFault::StuckZero, 6);
    assert_eq!((m.v_dc_v, m.i_abc_a[0]), (0.0, 2.0));
    let (_, m) = inject(SensorFault::Dropout { zero: true }, 0);
    assert_eq!(m, Measurements::default());
    let (first, m) = inject(SensorFault::Dropout { zero: false }, 0);
    assert_eq!(m, first);
    let (_, m) = inject(SensorFault::Gain { gain: 1.2 }, 6);
    assert_eq!(m.v_dc_v, 710.0 * 1.2);
    let (_, m) = inject(SensorFault::Offset { pu: 0.5 }, 1);
    assert_eq!(m.i_abc_a, [2.0, 4.5, -0.5]);
    let (_, m) = inject(SensorFault::BitFlip { bit: 31 }, 4);
    assert_eq!(m.v_abc_v[1], 150.0);
    let (_, m) = inject(SensorFault::NonFinite { value: f32::NAN }, 2);
    assert!(m.i_abc_a[2].is_nan() && m.i_abc_a[..2] == [2.0, -0.5]);
    let (_, m) = inject(SensorFault::BitFlip { bit: 30 }, 6);
    assert_eq!(m.v_dc_v, f32::from_bits(710.0f32.to_bits() ^ (1 << 30)));
    // Without an injection, the frame passes unchanged.
    let mut j = Injector::new(10.0, 320.0, 700.0);
    assert_eq!(j.apply(&frame(), None), frame());
}

#[test]
fn draws_are_reproducible_and_within_their_ranges() {
    let ts = 1.0 / 4000.0;
    let (mut a, mut b) = (StdRng::seed_from_u64(7), StdRng::seed_from_u64(7));
    for _ in 0..2000 {
        let i = Injection::draw(&mut a, ts);
        // Debug text: a NaN value is not equal to itself.
        assert_eq!(
            format!("{i:?}"),
            format!("{:?}", Injection::draw(&mut b, ts))
        );
        assert!(i.channel < CHANNELS.len() && i.ticks >= 1);
        let ms = i.ticks as f64 * ts * 1e3;
        match i.fault {
            SensorFault::Spike { pu } => assert_eq!((pu.abs(), i.ticks), (10.0, 1)),
            SensorFault::BitFlip { bit } => assert!(bit < 32 && i.ticks == 1),
            SensorFault::NonFinite { value } => assert!(!value.is_finite() && i.ticks == 1),
            SensorFault::StuckLast | SensorFault::StuckZero => {
                assert!((1.0..=100.0).contains(&ms))
            }
            SensorFault::Dropout { .. } => assert!(i.ticks <= 20),
            SensorFault::Gain { gain } => assert!(gain == 0.8 || gain == 1.2),
            SensorFault::Offset { pu } => assert!((0.05..=0.5).contains(&pu.abs())),
        }
    }
}

/// A short campaign (1e6 ticks: 31 s of Table I and 2.5 s of Table II
/// per VA design): the safety properties hold on every tick and every
/// trip is followed by running again.
#[test]
fn a_short_campaign_is_safe_and_the_converter_comes_back() {
    let dir = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../params/scenarios"));
    let all = cases(dir, 1_000_000, 1, 1).unwrap();
    let reports: Vec<CaseReport> = all.iter().map(|c| run_case(c, &|_| {}).unwrap()).collect();
    let s = summarise(&reports);
    assert_eq!(s.panics, 0);
    assert_eq!(s.unsafe_outputs, 0);
    let trials: u64 = s.kinds.values().map(|k| k.injections).sum();
    let detected: u64 = s.kinds.values().map(|k| k.detected).sum();
    let not_back: u64 = s.kinds.values().map(|k| k.not_recovered).sum();
    assert!(
        trials >= 20 && detected >= 5,
        "{trials} trials, {detected} detected"
    );
    assert_eq!(not_back, 0, "{s:#?}");
    for r in &reports {
        for t in &r.trials {
            if t.trip.is_some() {
                assert!(t.recovered_after_ticks.is_some(), "{t:?}");
            }
        }
    }
    // Spikes to 10 pu on a phase current or voltage trip at once.
    let spikes: Vec<&Trial> = reports
        .iter()
        .flat_map(|r| &r.trials)
        .filter(|t| {
            matches!(t.injection.fault, SensorFault::Spike { .. }) && t.injection.channel < 6
        })
        .collect();
    assert!(!spikes.is_empty());
    assert!(
        spikes.iter().all(|t| t.detected_after_ticks == Some(0)),
        "{spikes:?}"
    );
}
