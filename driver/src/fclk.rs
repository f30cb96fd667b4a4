//! FCLK0's rate as the Linux kernel chooses it, a model of the Zynq-7000 clock tree's rounding.
//!
//! The Zynq clock driver (drivers/clk/zynq/clkc.c, `zynq_clk_register_fclk`) builds each
//! FCLK as PLL → mux → `div0` (6 bits, one-based, no `CLK_SET_RATE_PARENT`) → `div1` (6
//! bits, one-based, `CLK_SET_RATE_PARENT`) → gate. A rate asked through
//! `assigned-clock-rates`, fclkcfg or `clk_set_rate` goes through `div1`'s
//! `clk_divider_bestdiv` (drivers/clk/clk-divider.c): for each `div1` value `i` up to
//! `min(ULONG_MAX / rate, 63)` it asks `div0` for `rate * i` (`div0` takes
//! `DIV_ROUND_UP(pll, rate * i)` clamped to 1..=63, giving `DIV_ROUND_UP(pll, div0)`), and
//! keeps the first `DIV_ROUND_UP(div0_rate, i)` that is the highest **not above** the
//! request. So a request one hertz below `pll / 6` rounded up gets `pll / 7`: a 50 MHz
//! PS_CLK (PYNQ-Z2) makes the IO PLL exactly 1 GHz, `DIV_ROUND_UP(1e9, 6)` is 166,666,667,
//! and a request of 166,666,666 gets 142,857,143.
//!
//! `unsigned long` is 32 bits on the Cortex-A9, which bounds `i` (`ULONG_MAX / rate`).

/// A divider's largest value (6 bits, one-based).
pub const DIVIDER_MAX: u64 = 63;

/// `ULONG_MAX` on the Zynq-7000's 32-bit kernel.
const ULONG_MAX: u64 = u32::MAX as u64;

/// What the kernel sets: the rate and the two dividers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FclkSetting {
    /// FCLK's rate in Hz (`DIV_ROUND_UP(DIV_ROUND_UP(pll, div0), div1)`).
    pub rate: u64,
    /// FPGAn_CLK_CTRL.DIVISOR0.
    pub div0: u64,
    /// FPGAn_CLK_CTRL.DIVISOR1.
    pub div1: u64,
}

/// `div0`'s answer to a rate (its parent, the PLL, is fixed): the divider and its rate.
fn div0_round(pll_hz: u64, rate: u64) -> (u64, u64) {
    let div = pll_hz.div_ceil(rate.max(1)).clamp(1, DIVIDER_MAX);
    (div, pll_hz.div_ceil(div))
}

/// The setting the kernel picks for `request_hz` from a PLL at `pll_hz`
/// (clk-divider.c's `clk_divider_bestdiv` on `div1`, with `div0` beneath it).
pub fn kernel_setting(pll_hz: u64, request_hz: u64) -> FclkSetting {
    let rate = request_hz.max(1);
    let maxdiv = (ULONG_MAX / rate).min(DIVIDER_MAX);
    let mut best: Option<FclkSetting> = None;
    for i in 1..=maxdiv {
        let (div0, parent) = div0_round(pll_hz, rate * i);
        let now = parent.div_ceil(i);
        if now <= rate && best.is_none_or(|b| now > b.rate) {
            best = Some(FclkSetting {
                rate: now,
                div0,
                div1: i,
            });
        }
    }
    // None fits: the largest div1 over div0's answer to 1 Hz.
    best.unwrap_or_else(|| {
        let (div0, parent) = div0_round(pll_hz, 1);
        FclkSetting {
            rate: parent.div_ceil(DIVIDER_MAX),
            div0,
            div1: DIVIDER_MAX,
        }
    })
}

/// The rate the kernel picks for `request_hz` from a PLL at `pll_hz`.
pub fn kernel_rate(pll_hz: u64, request_hz: u64) -> u64 {
    kernel_setting(pll_hz, request_hz).rate
}

/// The lowest request that still gets `pll_hz / divisor` (`DIV_ROUND_UP`): what a tree
/// must ask for that divisor on that PLL.
pub fn least_request_for(pll_hz: u64, divisor: u64) -> u64 {
    pll_hz.div_ceil(divisor)
}

/// The IO PLLs of the boards the design is built for (bitstreams/build_bd.tcl's BOARDS:
/// PS_CLK x FBDIV, as the kernel computes it from the tree's `ps-clk-frequency`):
/// ZedBoard, Zybo Z7-20, ZC706 and Mini-ITX at 33,333,333 x 30, PYNQ-Z2 at 50 MHz x 20.
pub const BOARD_IO_PLLS_HZ: [u64; 2] = [33_333_333 * 30, 50_000_000 * 20];

/// The shipped overlays' `assigned-clock-rates` for FCLK0 (bitstreams/harrier-overlay.dtso,
/// harrier-boot-overlay.dtso): the least request that gets /6 of a 1 GHz IO PLL.
pub const OVERLAY_REQUEST_HZ: u64 = 166_666_667;

/// A known board's IO PLL and the divisor (div0 x div1) that give exactly `measured_hz`
/// (`DIV_ROUND_UP(pll, divisor)`), if one does.
pub fn board_division(measured_hz: u64) -> Option<(u64, u64)> {
    BOARD_IO_PLLS_HZ.iter().find_map(|&pll| {
        (1..=DIVIDER_MAX * DIVIDER_MAX)
            .find(|&d| pll.div_ceil(d) == measured_hz)
            .map(|d| (pll, d))
    })
}

/// Why FCLK0 runs at `measured_hz` rather than near `expected_hz`, if a board's IO PLL
/// divided by the two dividers gives exactly `measured_hz`: the divisor it is, the one
/// `expected_hz` needs, and the least request that gets it.
pub fn explain(measured_hz: u64, expected_hz: u64) -> Option<String> {
    BOARD_IO_PLLS_HZ.iter().find_map(|&pll| {
        let divisor = (1..=DIVIDER_MAX * DIVIDER_MAX).find(|&d| pll.div_ceil(d) == measured_hz)?;
        let want = (pll + expected_hz / 2) / expected_hz.max(1);
        let fits = (1..=DIVIDER_MAX * DIVIDER_MAX).contains(&want) && want != divisor;
        Some(if fits {
            format!(
                "that is an IO PLL of {pll} Hz / {divisor}: the kernel keeps the highest rate not above the request (clk-divider.c), so /{want} needs a request of at least {} Hz",
                least_request_for(pll, want)
            )
        } else {
            format!("that is an IO PLL of {pll} Hz / {divisor}")
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const PYNQ_Z2_IO_PLL: u64 = 50_000_000 * 20;
    const ZEDBOARD_IO_PLL: u64 = 33_333_333 * 30;

    #[test]
    fn the_issue_s_numbers() {
        // A 50 MHz PS_CLK: the overlays' old request falls to /7.
        assert_eq!(
            kernel_setting(PYNQ_Z2_IO_PLL, 166_666_666),
            FclkSetting {
                rate: 142_857_143,
                div0: 7,
                div1: 1
            }
        );
        assert_eq!(kernel_rate(PYNQ_Z2_IO_PLL, 166_666_667), 166_666_667);
        // A 33.33 MHz PS_CLK happens to land below the request.
        assert_eq!(kernel_rate(ZEDBOARD_IO_PLL, 166_666_666), 166_666_665);
        assert_eq!(kernel_rate(ZEDBOARD_IO_PLL, 166_666_667), 166_666_665);
        assert_eq!(least_request_for(PYNQ_Z2_IO_PLL, 6), 166_666_667);
        // QEMU's IO PLL at reset (26 x 33.33 MHz): /6.
        assert_eq!(kernel_rate(33_333_333 * 26, 166_666_667), 144_444_443);
    }

    #[test]
    fn the_rates_linux_6_1_chose_in_the_emulated_zynq() {
        // Debian's 6.1 kernel (bitstreams/qemu/build-kernel.sh) on QEMU's xilinx-zynq-a9,
        // IO PLL at its reset value 866,666,658 Hz: each request written to fclkcfg's
        // /sys/class/fclkcfg/fclk0/rate and the rate read back (the boot overlay merged,
        // u-dma-buf and fclkcfg loaded; the guest script is in bitstreams/qemu/README.md).
        let pll = 866_666_658;
        for (asked, kernel) in [
            (166_666_667, 144_444_443),
            (166_666_666, 144_444_443),
            (144_444_443, 144_444_443),
            (144_444_442, 123_809_523),
            (123_809_522, 108_333_333),
            (100_000_000, 96_296_296),
            (50_000_000, 48_148_148),
            (10_000_000, 9_961_686),
            (1_000_000, 999_616),
            (200_000, 218_359),
            (866_666_658, 866_666_658),
            (1_733_333_316, 866_666_658),
        ] {
            assert_eq!(kernel_rate(pll, asked), kernel, "asked {asked}");
        }
    }

    #[test]
    fn a_board_rate_is_identified() {
        assert_eq!(board_division(166_666_665), Some((ZEDBOARD_IO_PLL, 6)));
        assert_eq!(board_division(142_857_143), Some((PYNQ_Z2_IO_PLL, 7)));
        assert_eq!(board_division(144_444_443), None);
        assert_eq!(kernel_rate(PYNQ_Z2_IO_PLL, OVERLAY_REQUEST_HZ), 166_666_667);
    }

    #[test]
    fn a_rounded_down_rate_is_explained() {
        let why = explain(142_857_143, 166_666_666).unwrap();
        assert!(why.contains("1000000000 Hz / 7"), "{why}");
        assert!(why.contains("at least 166666667 Hz"), "{why}");
        assert_eq!(explain(123_456_789, 166_666_666), None);
    }

    #[test]
    fn both_dividers_and_the_edges() {
        // 10 MHz from 1 GHz needs /100: div0 alone stops at 63, so div1 takes part.
        let s = kernel_setting(PYNQ_Z2_IO_PLL, 10_000_000);
        assert_eq!(s.rate, 10_000_000);
        assert_eq!(s.div0 * s.div1, 100);
        // Below PLL / (63 * 63): nothing fits; the kernel's fallback, 63 and 63.
        let s = kernel_setting(PYNQ_Z2_IO_PLL, 1);
        assert_eq!((s.div0, s.div1, s.rate), (63, 63, 251_953));
        // Above the PLL: /1.
        assert_eq!(kernel_rate(PYNQ_Z2_IO_PLL, 2_000_000_000), PYNQ_Z2_IO_PLL);
        // Never above the request, whatever it is.
        for req in (1_000_000..400_000_000).step_by(9_999_991) {
            let s = kernel_setting(ZEDBOARD_IO_PLL, req);
            assert!(s.rate <= req, "{req}: {s:?}");
            assert_eq!(ZEDBOARD_IO_PLL.div_ceil(s.div0).div_ceil(s.div1), s.rate);
        }
    }
}
