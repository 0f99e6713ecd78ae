use l04_math::{FilterKind, LowPass, LowPassDesign};

fn design(kind: FilterKind) -> LowPassDesign {
    LowPassDesign { kind, cutoff_hz: 4.0, sample_period_s: 0.001 }
}

/// The frequency where the discrete gain crosses 1/√2, by bisection on the magnitude.
fn minus_3db_hz(d: &LowPassDesign) -> f64 {
    let (mut lo, mut hi) = (0.01, 400.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if d.gain_at(mid) > std::f64::consts::FRAC_1_SQRT_2 { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

#[test]
fn minus_3db_point_is_4hz_within_1_percent() {
    for kind in [FilterKind::FirstOrder, FilterKind::Butterworth2] {
        let f = minus_3db_hz(&design(kind));
        assert!((f - 4.0).abs() / 4.0 < 0.01, "{kind:?}: −3 dB at {f} Hz");
    }
    // Butterworth is pre-warped: exact.
    assert!((minus_3db_hz(&design(FilterKind::Butterworth2)) - 4.0).abs() < 1e-9);
}

#[test]
fn simulated_sine_amplitude_matches_the_frequency_response() {
    for kind in [FilterKind::FirstOrder, FilterKind::Butterworth2] {
        let d = design(kind);
        let mut f = LowPass::<1>::new(d, [0.0]).unwrap();
        let mut peak: f64 = 0.0;
        for k in 0..20_000 {
            let t = k as f64 * 0.001;
            let y = f.step(&[(std::f64::consts::TAU * 4.0 * t).sin()])[0];
            if t > 10.0 {
                peak = peak.max(y.abs());
            }
        }
        let expected = d.gain_at(4.0);
        assert!((peak - expected).abs() < 2e-3, "{kind:?}: amplitude {peak}, response {expected}");
    }
}

#[test]
fn first_order_step_response_has_the_derived_time_constant() {
    let d = design(FilterKind::FirstOrder);
    let tau = d.time_constant_s();
    assert!((tau - 0.039_788_735_772_973_836).abs() < 1e-15, "τ = 1/(2π·4 Hz)");
    let mut f = LowPass::<1>::new(d, [0.0]).unwrap();
    let mut crossed_at = None;
    for n in 0..400 {
        let y = f.step(&[1.0])[0];
        // Exact discretisation: y_n = 1 − exp(−(n+1)·T/τ) at every sample.
        let exact = 1.0 - (-((n + 1) as f64) * 0.001 / tau).exp();
        assert!((y - exact).abs() < 1e-12, "sample {n}: {y} vs {exact}");
        if crossed_at.is_none() && y >= 1.0 - (-1.0f64).exp() {
            crossed_at = Some(n + 1);
        }
    }
    // 63.2 % is reached after τ/T = 39.8 samples, i.e. at the 40th.
    assert_eq!(crossed_at, Some(40));
}

#[test]
fn reset_starts_at_rest_without_transient() {
    for kind in [FilterKind::FirstOrder, FilterKind::Butterworth2] {
        let mut f = LowPass::<3>::new(design(kind), [0.0; 3]).unwrap();
        f.reset([0.5, -0.2, 0.61]);
        for _ in 0..500 {
            let y = *f.step(&[0.5, -0.2, 0.61]);
            for (a, b) in y.iter().zip([0.5, -0.2, 0.61]) {
                assert!((a - b).abs() < 1e-12, "{kind:?}");
            }
        }
    }
}

#[test]
fn invalid_designs_are_refused() {
    let bad = [
        LowPassDesign { cutoff_hz: 0.0, ..design(FilterKind::FirstOrder) },
        LowPassDesign { cutoff_hz: 600.0, ..design(FilterKind::FirstOrder) },
        LowPassDesign { sample_period_s: -1.0, ..design(FilterKind::Butterworth2) },
        LowPassDesign { cutoff_hz: f64::NAN, ..design(FilterKind::Butterworth2) },
    ];
    for d in bad {
        assert!(LowPass::<1>::new(d, [0.0]).is_err(), "{d:?}");
    }
}
