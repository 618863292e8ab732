//! The estimator behind [`super::estimate_oscillation`]: detrending,
//! weighting and CIC decimation, the multichannel matrix pencil, the
//! dominant mode and its envelope (see the module docs of [`super`]).

use super::*;

/// Fewest decimated samples accepted (three pencil lengths of 8).
pub(super) const MIN_DECIMATED: usize = 24;
/// Cascaded moving averages of the anti-alias filter.
pub(super) const CIC_ORDER: usize = 3;
/// Eigenvalues below this fraction of the largest are rounding noise.
pub(super) const ROUNDING_FLOOR: f64 = 1e-13;

/// Data after detrending, weighting and decimation.
pub(super) struct Prepared {
    pub(super) ts_dec_s: f64,
    /// Decimation factor `D`.
    pub(super) factor: usize,
    /// Original sample index of decimated sample 0 (filter latency).
    pub(super) n0: usize,
    /// Anti-alias filter taps (sum 1), applied as `y[k] = sum h[m] x[n0 + kD - m]`.
    pub(super) taps: Vec<f64>,
    /// [`decimated_noise_colour`] of the taps.
    pub(super) noise_colour: f64,
    pub(super) weights: Vec<f64>,
    pub(super) data: Vec<Vec<Complex64>>,
    pub(super) is_real: bool,
    pub(super) f_lo_hz: f64,
    pub(super) f_hi_hz: f64,
}

pub(super) struct Mode {
    pub(super) s_per_s: Complex64,
    /// Residue per channel (weighted units), at window sample 0.
    pub(super) coeffs: Vec<Complex64>,
    pub(super) energy: f64,
}

pub(super) struct ModeFit {
    pub(super) modes: Vec<Mode>,
    /// Largest Gram eigenvalue expected from noise alone.
    pub(super) noise_edge: f64,
    pub(super) pencil_len: usize,
    pub(super) rows: usize,
    pub(super) window: usize,
}

pub(super) fn estimate(
    ts_s: f64,
    data: Vec<Vec<Complex64>>,
    is_real: bool,
    options: &OscillationOptions,
) -> Result<Oscillation, OscillationError> {
    if !(options.f_min_hz >= 0.0
        && options.f_max_hz > options.f_min_hz
        && options.oversampling >= 2.0)
    {
        return Err(OscillationError::InvalidOptions);
    }
    let n_channels = data.len();
    let n = data.first().map_or(0, Vec::len);
    let Some(prep) = prepare(ts_s, data, is_real, options)? else {
        return Ok(Oscillation::none(
            n_channels,
            n.saturating_sub(1) as f64 * ts_s,
        ));
    };
    let k_all = prep.data.first().map_or(0, Vec::len);
    let end_time_s = |k_end: usize| (prep.n0 + k_end.saturating_sub(1) * prep.factor) as f64 * ts_s;

    let Some(first) = fit_modes(&prep, k_all, options)? else {
        return Ok(Oscillation::none(n_channels, end_time_s(k_all)));
    };
    let Some(dominant) = pick_dominant(&prep, &first, options) else {
        return Ok(Oscillation::none(n_channels, end_time_s(k_all)));
    };
    let f0_hz = first.modes[dominant].s_per_s.im / (2.0 * PI);

    let mut fit = first;
    let mut dominant = dominant;
    let mut k_end = k_all;
    let mut env = envelope(&prep, f0_hz, k_all);
    if options.trim_saturation {
        if let Some(k_cut) = env.as_ref().and_then(saturation_cut) {
            if k_cut >= MIN_DECIMATED && k_cut < k_all {
                if let Some(refit) = fit_modes(&prep, k_cut, options)? {
                    if let Some(d) = pick_dominant(&prep, &refit, options) {
                        fit = refit;
                        dominant = d;
                        k_end = k_cut;
                        let f_hz = fit.modes[d].s_per_s.im / (2.0 * PI);
                        env = envelope(&prep, f_hz, k_end);
                    }
                }
            }
        }
    }

    let mode = &fit.modes[dominant];
    let s = mode.s_per_s;
    let z_o = (s * ts_s).exp();
    let gain = filter_gain(&prep.taps, z_o);
    // Residue at original sample 0: c_w = c_0 H(z_o) z_o^n0.
    let to_start = (gain * (s * (prep.n0 as f64 * ts_s)).exp()).norm();
    let side = if prep.is_real { 2.0 } else { 1.0 };
    let channel_amplitudes: Vec<f64> = mode
        .coeffs
        .iter()
        .zip(&prep.weights)
        .map(|(c, &w)| {
            if w > 0.0 && to_start > 0.0 {
                side * c.norm() / (w * to_start)
            } else {
                0.0
            }
        })
        .collect();
    let amplitude = channel_amplitudes.iter().copied().fold(0.0, f64::max);
    Ok(Oscillation {
        dominant_hz: s.im / (2.0 * PI),
        growth_per_s: s.re,
        amplitude,
        channel_amplitudes,
        envelope_growth_per_s: env.as_ref().and_then(|e| envelope_growth(e, prep.ts_dec_s)),
        fit_start_s: 0.0,
        fit_end_s: end_time_s(k_end),
        model_order: fit.modes.len(),
    })
}

/// Detrend, weight and decimate. `None` when every channel is flat (no
/// variation beyond rounding of its level).
pub(super) fn prepare(
    ts_s: f64,
    mut data: Vec<Vec<Complex64>>,
    is_real: bool,
    options: &OscillationOptions,
) -> Result<Option<Prepared>, OscillationError> {
    let fs_hz = 1.0 / ts_s;
    let f_hi_hz = options.f_max_hz.min(0.5 * fs_hz);
    let factor = ((fs_hz / (options.oversampling * f_hi_hz)).floor() as usize).max(1);
    let taps = cic_taps(factor, CIC_ORDER);
    let n = data.first().map_or(0, Vec::len);
    let n0 = taps.len() - 1;
    let k_all = if n > n0 { (n - 1 - n0) / factor + 1 } else { 0 };
    if k_all < MIN_DECIMATED {
        return Err(OscillationError::TooShort {
            n_decimated: k_all,
            needed: MIN_DECIMATED,
        });
    }

    let mut weights = Vec::with_capacity(data.len());
    for x in data.iter_mut() {
        let level = x.iter().map(|v| v.norm()).fold(0.0, f64::max);
        remove_linear_trend(x);
        let rms = (x.iter().map(|v| v.norm_sqr()).sum::<f64>() / n as f64).sqrt();
        // Flat: nothing left but the rounding of the operating point.
        let flat = rms <= 1e-13 * level || rms == 0.0;
        weights.push(match (flat, options.normalise_channels) {
            (true, _) => 0.0,
            (false, true) => 1.0 / rms,
            (false, false) => 1.0,
        });
    }
    if weights.iter().all(|&w| w == 0.0) {
        return Ok(None);
    }
    let decimated = data
        .iter()
        .zip(&weights)
        .map(|(x, &w)| {
            (0..k_all)
                .map(|k| {
                    let end = n0 + k * factor;
                    taps.iter()
                        .enumerate()
                        .map(|(m, &h)| x[end - m] * h)
                        .sum::<Complex64>()
                        * w
                })
                .collect()
        })
        .collect();
    let ts_dec_s = ts_s * factor as f64;
    Ok(Some(Prepared {
        ts_dec_s,
        factor,
        n0,
        noise_colour: decimated_noise_colour(&taps, factor),
        taps,
        weights,
        data: decimated,
        is_real,
        f_lo_hz: options.f_min_hz,
        f_hi_hz: f_hi_hz.min(0.5 / ts_dec_s),
    }))
}

/// Taps of `order` cascaded `d`-sample moving averages (unit DC gain).
pub(super) fn cic_taps(d: usize, order: usize) -> Vec<f64> {
    let boxcar = vec![1.0 / d as f64; d];
    let mut h = vec![1.0];
    for _ in 0..order.max(1) {
        if d == 1 {
            break;
        }
        let mut next = vec![0.0; h.len() + d - 1];
        for (i, &a) in h.iter().enumerate() {
            for (j, &b) in boxcar.iter().enumerate() {
                next[i + j] += a * b;
            }
        }
        h = next;
    }
    h
}

/// Spread `max S / median S` of the power spectrum `S` of white noise after
/// the anti-alias filter and decimation by `factor` (aliases summed): the
/// noise eigenvalues of the Gram matrix follow `S`, so its largest one sits
/// this factor above the median one. 1 without decimation.
pub(super) fn decimated_noise_colour(taps: &[f64], factor: usize) -> f64 {
    if factor <= 1 {
        return 1.0;
    }
    let n_grid = 64;
    let mut s: Vec<f64> = (0..=n_grid)
        .map(|i| {
            // Decimated frequency nu in [0, 1/2] cycles per decimated sample.
            let nu = 0.5 * i as f64 / n_grid as f64;
            (0..factor)
                .map(|k| {
                    let w = 2.0 * PI * (nu + k as f64) / factor as f64;
                    filter_gain(taps, Complex64::from_polar(1.0, w)).norm_sqr()
                })
                .sum()
        })
        .collect();
    s.sort_by(f64::total_cmp);
    let median = s[n_grid / 2];
    let max = s[n_grid];
    if median > 0.0 {
        max / median
    } else {
        1.0
    }
}

/// Gain of the anti-alias filter on the mode `z^n`: `sum_m h[m] z^-m`.
pub(super) fn filter_gain(taps: &[f64], z: Complex64) -> Complex64 {
    let z_inv = 1.0 / z;
    let mut power = Complex64::new(1.0, 0.0);
    let mut sum = Complex64::new(0.0, 0.0);
    for &h in taps {
        sum += power * h;
        power *= z_inv;
    }
    sum
}

/// Subtract the least-squares line `a + b n`.
pub(super) fn remove_linear_trend(x: &mut [Complex64]) {
    let n = x.len();
    if n == 0 {
        return;
    }
    let n_mid = (n as f64 - 1.0) / 2.0;
    let mean = x.iter().sum::<Complex64>() / n as f64;
    let (mut sxy, mut sxx) = (Complex64::new(0.0, 0.0), 0.0);
    for (k, v) in x.iter().enumerate() {
        let dk = k as f64 - n_mid;
        sxy += (v - mean) * dk;
        sxx += dk * dk;
    }
    let slope = if sxx > 0.0 {
        sxy / sxx
    } else {
        Complex64::new(0.0, 0.0)
    };
    for (k, v) in x.iter_mut().enumerate() {
        *v -= mean + slope * (k as f64 - n_mid);
    }
}

/// Hankel Gram matrix `G[i][k] = sum_n x[n+i] conj(x[n+k])`, `n < rows`,
/// added into `g`: first row directly, the rest by the shift recursion
/// `G[i][k] = G[i-1][k-1] - x[i-1] conj(x[k-1]) + x[i-1+rows] conj(x[k-1+rows])`.
pub(super) fn add_hankel_gram(x: &[Complex64], p: usize, g: &mut DMatrix<Complex64>) {
    let rows = x.len() + 1 - p;
    let mut local = DMatrix::<Complex64>::zeros(p, p);
    for k in 0..p {
        local[(0, k)] = (0..rows).map(|n| x[n] * x[n + k].conj()).sum();
    }
    for i in 1..p {
        for k in i..p {
            local[(i, k)] = local[(i - 1, k - 1)] - x[i - 1] * x[k - 1].conj()
                + x[i - 1 + rows] * x[k - 1 + rows].conj();
        }
    }
    for i in 0..p {
        for k in i..p {
            g[(i, k)] += local[(i, k)];
            if k != i {
                g[(k, i)] += local[(i, k)].conj();
            }
        }
    }
}

/// Matrix-pencil (LS-ESPRIT) fit over decimated samples `0..k_end`.
/// `None` when nothing stands above the noise floor.
pub(super) fn fit_modes(
    prep: &Prepared,
    k_end: usize,
    options: &OscillationOptions,
) -> Result<Option<ModeFit>, OscillationError> {
    let window = k_end;
    let p = (window / 3).min(options.max_pencil_len).max(8);
    if window < MIN_DECIMATED {
        return Err(OscillationError::TooShort {
            n_decimated: window,
            needed: MIN_DECIMATED,
        });
    }
    let rows = window + 1 - p;
    let mut g = DMatrix::<Complex64>::zeros(p, p);
    for x in &prep.data {
        add_hankel_gram(&x[..window], p, &mut g);
    }
    let eig = SymmetricEigen::try_new(g, f64::EPSILON, 1_000_000)
        .ok_or(OscillationError::SolverFailed)?;
    let mut order_idx: Vec<usize> = (0..p).collect();
    order_idx.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let lambda: Vec<f64> = order_idx
        .iter()
        .map(|&i| eig.eigenvalues[i].max(0.0))
        .collect();
    let lambda_max = lambda[0];
    if lambda_max <= 0.0 {
        return Ok(None);
    }
    // Largest eigenvalue that noise alone would give: the median (noise
    // level) times the spectral spread of the decimated noise times the
    // Marchenko-Pastur edge (1 + sqrt(p / rows))^2 of a finite sample.
    let noise_edge =
        lambda[p / 2] * prep.noise_colour * (1.0 + (p as f64 / rows as f64).sqrt()).powi(2);
    let threshold = (options.detection_ratio * noise_edge).max(ROUNDING_FLOOR * lambda_max);
    let max_modes = options.max_modes.min(p / 3).max(1);
    let mut m = lambda
        .iter()
        .take(max_modes)
        .filter(|&&l| l > threshold)
        .count();
    if m == 0 {
        return Ok(None);
    }
    // Do not split a near-degenerate pair (a real oscillation's two modes).
    if m < max_modes && lambda[m] > 0.5 * lambda[m - 1] && lambda[m] > threshold * 0.1 {
        m += 1;
    }

    let e = DMatrix::from_fn(p, m, |i, k| eig.eigenvectors[(i, order_idx[k])]);
    let e_up = e.rows(0, p - 1).into_owned();
    let e_down = e.rows(1, p - 1).into_owned();
    let psi = e_up
        .svd(true, true)
        .solve(&e_down, 1e-12)
        .map_err(|_| OscillationError::SolverFailed)?;
    let poles = Schur::try_new(psi, f64::EPSILON, 10_000)
        .and_then(|schur| schur.eigenvalues())
        .ok_or(OscillationError::SolverFailed)?;

    // Keep the poles that are usable exponentials.
    let s_dec: Vec<Complex64> = poles
        .iter()
        .filter(|z| z.norm() > 0.0 && z.re.is_finite() && z.im.is_finite())
        .map(|z| z.ln())
        .collect();
    if s_dec.is_empty() {
        return Ok(None);
    }

    // Residues: least squares on unit-norm Vandermonde columns, each
    // referenced to its largest sample so that none over- or underflows.
    let n_modes = s_dec.len();
    let mut v = DMatrix::<Complex64>::zeros(window, n_modes);
    let mut reference = Vec::with_capacity(n_modes);
    for (col, &sd) in s_dec.iter().enumerate() {
        let k_ref = if sd.re > 0.0 { window - 1 } else { 0 };
        let mut norm_sqr = 0.0;
        for k in 0..window {
            let value = (sd * (k as f64 - k_ref as f64)).exp();
            norm_sqr += value.norm_sqr();
            v[(k, col)] = value;
        }
        let norm = norm_sqr.sqrt();
        for k in 0..window {
            v[(k, col)] /= norm;
        }
        reference.push((k_ref, norm));
    }
    let y = DMatrix::from_fn(window, prep.data.len(), |k, c| prep.data[c][k]);
    let b = v
        .svd(true, true)
        .solve(&y, 1e-10)
        .map_err(|_| OscillationError::SolverFailed)?;

    let modes = s_dec
        .iter()
        .zip(&reference)
        .enumerate()
        .map(|(i, (&sd, &(k_ref, norm)))| {
            let back = (sd * -(k_ref as f64)).exp() / norm;
            let coeffs: Vec<Complex64> = (0..prep.data.len()).map(|c| b[(i, c)] * back).collect();
            let energy = (0..prep.data.len()).map(|c| b[(i, c)].norm_sqr()).sum();
            Mode {
                s_per_s: sd / prep.ts_dec_s,
                coeffs,
                energy,
            }
        })
        .collect();
    Ok(Some(ModeFit {
        modes,
        noise_edge,
        pencil_len: p,
        rows,
        window,
    }))
}

/// Most energetic in-band mode standing above the noise floor.
pub(super) fn pick_dominant(
    prep: &Prepared,
    fit: &ModeFit,
    options: &OscillationOptions,
) -> Option<usize> {
    let window_s = fit.window as f64 * prep.ts_dec_s;
    let f_lo_hz = prep.f_lo_hz.max(1.0 / window_s);
    let best = fit
        .modes
        .iter()
        .enumerate()
        .filter(|(_, m)| {
            let f_hz = m.s_per_s.im / (2.0 * PI);
            let in_band = f_hz.abs() >= f_lo_hz && f_hz.abs() <= prep.f_hi_hz;
            // Real channels: each oscillation is a conjugate pair; keep f > 0.
            in_band && (!prep.is_real || f_hz > 0.0)
        })
        .max_by(|a, b| a.1.energy.total_cmp(&b.1.energy))?;
    // A mode of energy E over the window adds about E p rows / window to a
    // Gram eigenvalue; it must stand `detection_ratio` above the floor.
    let eigen_share = best.1.energy * (fit.pencil_len * fit.rows) as f64 / fit.window as f64;
    (eigen_share > options.detection_ratio * fit.noise_edge).then_some(best.0)
}

/// ComponentEnvelope of the component at `f_hz`: Hann-weighted averages of the
/// demodulated decimated data, combined over channels.
pub(super) struct ComponentEnvelope {
    /// Decimated index of each window's centre.
    pub(super) centre: Vec<f64>,
    pub(super) value: Vec<f64>,
}

pub(super) fn envelope(prep: &Prepared, f_hz: f64, k_end: usize) -> Option<ComponentEnvelope> {
    let periods = 6.0;
    let per_period = 1.0 / (f_hz.abs() * prep.ts_dec_s);
    let mut w = (periods * per_period).round() as usize;
    w = w.min(k_end / 10);
    if w < 4 || !per_period.is_finite() {
        return None;
    }
    let hop = (w / 2).max(1);
    let hann: Vec<f64> = (0..w)
        .map(|m| 0.5 - 0.5 * (2.0 * PI * (m as f64 + 0.5) / w as f64).cos())
        .collect();
    let hann_sum: f64 = hann.iter().sum();
    let side = if prep.is_real { 2.0 } else { 1.0 };
    let cycles = -f_hz * prep.ts_dec_s;
    let demod: Vec<Vec<Complex64>> = prep
        .data
        .iter()
        .map(|x| (0..k_end).map(|k| x[k] * rotor(cycles, k)).collect())
        .collect();
    let mut env = ComponentEnvelope {
        centre: Vec::new(),
        value: Vec::new(),
    };
    let mut start = 0;
    while start + w <= k_end {
        let power: f64 = demod
            .iter()
            .map(|q| {
                let avg: Complex64 = hann
                    .iter()
                    .zip(&q[start..start + w])
                    .map(|(&h, &v)| v * h)
                    .sum::<Complex64>()
                    / hann_sum;
                (avg * side).norm_sqr()
            })
            .sum();
        env.centre.push(start as f64 + (w as f64 - 1.0) / 2.0);
        env.value.push(power.sqrt());
        start += hop;
    }
    (env.value.len() >= 3).then_some(env)
}

/// Decimated index at which to stop the fit of an oscillation that grew and
/// then saturated (see the module doc); `None` when the envelope does not
/// show that pattern.
pub(super) fn saturation_cut(env: &ComponentEnvelope) -> Option<usize> {
    let n = env.value.len();
    let (j_max, &e_max) = env
        .value
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))?;
    if j_max + 2 >= n || e_max <= 0.0 {
        return None; // still growing at the end, or nothing there
    }
    let (j_min, &e_min) = env.value[..=j_max]
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    if e_min * 8.0 > e_max {
        return None; // no growth phase worth the name
    }
    let j_cut = (j_min..=j_max).find(|&j| env.value[j] * 4.0 >= e_max)?;
    Some(env.centre[j_cut].round() as usize)
}

/// Growth rate from `ln(envelope)` by least squares weighted by the
/// envelope squared.
pub(super) fn envelope_growth(env: &ComponentEnvelope, ts_dec_s: f64) -> Option<f64> {
    let pts: Vec<(f64, f64, f64)> = env
        .centre
        .iter()
        .zip(&env.value)
        .filter(|(_, &v)| v > 0.0)
        .map(|(&c, &v)| (c * ts_dec_s, v.ln(), v * v))
        .collect();
    if pts.len() < 3 {
        return None;
    }
    let w_sum: f64 = pts.iter().map(|p| p.2).sum();
    let t_mean = pts.iter().map(|p| p.2 * p.0).sum::<f64>() / w_sum;
    let l_mean = pts.iter().map(|p| p.2 * p.1).sum::<f64>() / w_sum;
    let sxy: f64 = pts
        .iter()
        .map(|p| p.2 * (p.0 - t_mean) * (p.1 - l_mean))
        .sum();
    let sxx: f64 = pts.iter().map(|p| p.2 * (p.0 - t_mean).powi(2)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}
