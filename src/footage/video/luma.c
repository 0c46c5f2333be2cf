/* Sequential decoding of a video's luma plane with FFmpeg's libraries, for the
 * `beamscope-luma` helper (see luma.rs, which owns the only caller).
 *
 * OpenCV's read() converts every decoded picture to BGR with swscale and copies it into
 * its Mat; the tracker then wants grey, which cost a second conversion. For the formats
 * whose first plane is the luma (planar YUV, NV12, grey: what H.264, HEVC, VP9 and MJPEG
 * decode to) the picture's grey is that plane as decoded, so this file hands it over as
 * it is and leaves the range to the caller. Any other pixel format, and a stream displayed
 * turned, is refused at opening, and the client reads through OpenCV instead.
 *
 * Written in C because the fields read here (AVFrame, AVCodecParameters, AVStream) are
 * laid out by the system's FFmpeg headers; the Rust side sees only these five functions. */
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/pixdesc.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

typedef struct bs_luma {
    AVFormatContext *format;
    AVCodecContext *codec;
    AVPacket *packet;
    AVFrame *frame;
    int stream;
    /* 1 once the demuxer has ended and the decoder has been told to drain */
    int draining;
} bs_luma;

static void say(char *err, size_t len, const char *what, int code) {
    char why[128] = "";
    if (code < 0)
        av_strerror(code, why, sizeof why);
    snprintf(err, len, "%s%s%s", what, code < 0 ? ": " : "", why);
}

/* 1 where every frame of this format carries its grey as plane 0, one byte a pixel */
static int luma_first(enum AVPixelFormat f) {
    const AVPixFmtDescriptor *d = av_pix_fmt_desc_get(f);
    if (!d || (d->flags & (AV_PIX_FMT_FLAG_RGB | AV_PIX_FMT_FLAG_PAL |
                           AV_PIX_FMT_FLAG_HWACCEL | AV_PIX_FMT_FLAG_BAYER |
                           AV_PIX_FMT_FLAG_FLOAT)))
        return 0;
    return d->nb_components >= 1 && d->comp[0].plane == 0 && d->comp[0].step == 1 &&
           d->comp[0].offset == 0 && d->comp[0].shift == 0 && d->comp[0].depth == 8;
}

void bs_luma_close(bs_luma *v) {
    if (!v)
        return;
    av_frame_free(&v->frame);
    av_packet_free(&v->packet);
    avcodec_free_context(&v->codec);
    avformat_close_input(&v->format);
    av_free(v);
}

bs_luma *bs_luma_open(const char *path, int threads, char *err, size_t len) {
    bs_luma *v = av_mallocz(sizeof *v);
    if (!v) {
        say(err, len, "out of memory", 0);
        return NULL;
    }
    int r = avformat_open_input(&v->format, path, NULL, NULL);
    if (r < 0) {
        say(err, len, "FFmpeg could not open the file", r);
        goto fail;
    }
    if ((r = avformat_find_stream_info(v->format, NULL)) < 0) {
        say(err, len, "FFmpeg found no stream information", r);
        goto fail;
    }
    const AVCodec *decoder = NULL;
    v->stream = av_find_best_stream(v->format, AVMEDIA_TYPE_VIDEO, -1, -1, &decoder, 0);
    if (v->stream < 0 || !decoder) {
        say(err, len, "no video stream FFmpeg can decode", v->stream);
        goto fail;
    }
    AVStream *st = v->format->streams[v->stream];
    /* A phone's clip displayed turned (its display matrix): OpenCV turns the pictures, so
     * its frames are the ones a user sees and gives hints on; here they would not be. */
    const int32_t *m = (const int32_t *)av_stream_get_side_data(st, AV_PKT_DATA_DISPLAYMATRIX, NULL);
    if (m && !(m[0] == 1 << 16 && m[1] == 0 && m[3] == 0 && m[4] == 1 << 16)) {
        snprintf(err, len, "the stream is displayed turned or mirrored (its display matrix)");
        goto fail;
    }
    AVCodecParameters *par = st->codecpar;
    if (!luma_first(par->format)) {
        const char *name = av_get_pix_fmt_name(par->format);
        snprintf(err, len, "pixel format %s has no 8-bit luma plane", name ? name : "unknown");
        goto fail;
    }
    v->codec = avcodec_alloc_context3(decoder);
    v->packet = av_packet_alloc();
    v->frame = av_frame_alloc();
    if (!v->codec || !v->packet || !v->frame) {
        say(err, len, "out of memory", 0);
        goto fail;
    }
    if ((r = avcodec_parameters_to_context(v->codec, par)) < 0) {
        say(err, len, "FFmpeg could not set up the decoder", r);
        goto fail;
    }
    /* threads 0 (and unset): FFmpeg's choice, a thread a core and one more. One core left
     * to the tracker was tried for H.264 on 2 cores and was no better taken over clips
     * (decision 0022); FFV1, slow to decode, lost a third of its rate. */
    v->codec->thread_count = threads > 0 ? threads : 0;
    v->codec->thread_type = FF_THREAD_FRAME | FF_THREAD_SLICE;
    if ((r = avcodec_open2(v->codec, decoder, NULL)) < 0) {
        say(err, len, "FFmpeg could not open the decoder", r);
        goto fail;
    }
    /* packets of other streams (audio) are never read into the decoder */
    for (unsigned i = 0; i < v->format->nb_streams; i++)
        if ((int)i != v->stream)
            v->format->streams[i]->discard = AVDISCARD_ALL;
    return v;
fail:
    bs_luma_close(v);
    return NULL;
}

/* The next picture in presentation order: 1 when there is one, 0 at the stream's end,
 * -1 on an error (in err). A packet that does not decode is passed over, as OpenCV does,
 * so that a damaged frame mid-stream does not end it. */
int bs_luma_next(bs_luma *v, char *err, size_t len) {
    for (;;) {
        int r = avcodec_receive_frame(v->codec, v->frame);
        if (r == 0) {
            if (!luma_first(v->frame->format)) {
                const char *name = av_get_pix_fmt_name(v->frame->format);
                snprintf(err, len, "the pixel format changed mid-stream to %s",
                         name ? name : "unknown");
                return -1;
            }
            return 1;
        }
        if (r == AVERROR_EOF)
            return 0;
        if (r != AVERROR(EAGAIN)) {
            say(err, len, "decoding failed", r);
            return -1;
        }
        if (v->draining) /* EAGAIN while draining: nothing more will come */
            return 0;
        for (;;) {
            r = av_read_frame(v->format, v->packet);
            if (r < 0) {
                /* the end of the file, or a file cut short: what was read is decoded */
                avcodec_send_packet(v->codec, NULL);
                v->draining = 1;
                break;
            }
            if (v->packet->stream_index != v->stream) {
                av_packet_unref(v->packet);
                continue;
            }
            r = avcodec_send_packet(v->codec, v->packet);
            av_packet_unref(v->packet);
            if (r == 0 || r == AVERROR(EAGAIN))
                break;
            if (r != AVERROR_INVALIDDATA) {
                say(err, len, "decoding failed", r);
                return -1;
            }
        }
    }
}

/* The current picture: its luma plane, the bytes from one row to the next, its size,
 * and 1 where its levels span 0-255 (JPEG range) rather than 16-235 (MPEG range). */
const uint8_t *bs_luma_plane(const bs_luma *v, int *stride, int *width, int *height,
                             int *full_range) {
    const AVFrame *f = v->frame;
    *stride = f->linesize[0];
    *width = f->width;
    *height = f->height;
    enum AVPixelFormat p = f->format;
    int jpeg = p == AV_PIX_FMT_YUVJ420P || p == AV_PIX_FMT_YUVJ422P ||
               p == AV_PIX_FMT_YUVJ444P || p == AV_PIX_FMT_YUVJ440P ||
               p == AV_PIX_FMT_YUVJ411P || p == AV_PIX_FMT_GRAY8;
    *full_range = jpeg || f->color_range == AVCOL_RANGE_JPEG;
    return f->data[0];
}

/* What the container says of the stream: its size, its frame count (0 where it gives
 * none) and the rate it plays at (0/1 where it gives none). The count is the one OpenCV
 * reports, so that both readers announce the same estimate: the stream's own count where
 * the container keeps one, else its duration times its rate, rounded. Both are estimates;
 * the stream ends where decoding stops. */
void bs_luma_info(const bs_luma *v, int *width, int *height, int64_t *frames, int *rate_num,
                  int *rate_den) {
    AVStream *st = v->format->streams[v->stream];
    *width = st->codecpar->width;
    *height = st->codecpar->height;
    AVRational rate = st->avg_frame_rate;
    if (rate.num <= 0 || rate.den <= 0)
        rate = av_guess_frame_rate(v->format, st, NULL);
    if (rate.num <= 0 || rate.den <= 0)
        rate = (AVRational){0, 1};
    *rate_num = rate.num;
    *rate_den = rate.den;
    int64_t n = st->nb_frames;
    if (n <= 0 && rate.num > 0) {
        double seconds = v->format->duration > 0 ? (double)v->format->duration / AV_TIME_BASE
                         : st->duration > 0      ? (double)st->duration * av_q2d(st->time_base)
                                                 : 0.0;
        double estimate = floor(seconds * av_q2d(rate) + 0.5);
        n = estimate > 0 && estimate < 1e15 ? (int64_t)estimate : 0;
    }
    *frames = n > 0 ? n : 0;
}
